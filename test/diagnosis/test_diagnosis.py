"""Sim-to-real diagnosis: the measurement-set format, effects, diagnose, predict, blind benchmark."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO

from microwalk_ros.cli.main import main
from microwalk_ros.diagnosis import DiagnosisSettings, benchmark, diagnose, measurements
from microwalk_ros.diagnosis.measurements import MeasurementError
from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.conditions import experiment, simulate
from microwalk_ros.studies.effects import BUILTIN, parse_effect
from microwalk_ros.studies.experiment import Condition, Numerics

pytestmark = pytest.mark.slow  # (pytest -m "not slow": the fast tests alone)

PLUGINS = str(Path(__file__).resolve().parents[1] / "plugins")


def _set(tmp_path, text: str, manifest: dict | None = None) -> Path:
    d = tmp_path / "set"
    d.mkdir(exist_ok=True)
    (d / "manifest.yaml").write_text(
        yaml.safe_dump(manifest or {"format": "microwalk-measurements/1", "robot": "proto_80mm", "surface": "wood"})
    )
    (d / "conditions.csv").write_text(text)
    return d


def test_measurement_set_errors_name_file_line_and_column(tmp_path):
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s\na,130,30,3.0\nb,abc,30,2.0\n")
    with pytest.raises(MeasurementError, match=r"conditions.csv: line 3: column frequency_hz: not a number"):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,velocity_mm_s\na,130,3.0\n")
    with pytest.raises(MeasurementError, match="missing required column.*amplitude_v"):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s\na,130,30,3\na,120,30,2\n")
    with pytest.raises(MeasurementError, match="line 3: column condition: duplicate id 'a'"):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s,payload_ratio\na,130,30,3,0.5\n")
    with pytest.raises(MeasurementError, match="line 2: column payload_ratio: must be >= 1"):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s,lab_note\na,130,30,3,ok\n")
    with pytest.warns(UserWarning, match="unknown column.*lab_note"):
        s = measurements.load(d)
    assert s.rows[0].extra == {"lab_note": "ok"} and s.rows[0].condition.surface == "wood"
    d = _set(
        tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s,gait\na,60,30,-5,in_phase\nb,130,30,3,\nc,1,1,1,x\n"
    )
    with pytest.raises(MeasurementError, match="line 4: column gait: unknown gait 'x'; allowed: tripod, in_phase"):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s,gait\na,60,30,-5,in_phase\nb,130,30,3,\n")
    assert [r.condition.gait for r in measurements.load(d).rows] == ["in_phase", "tripod"]
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s\na,130,30,3\nb,130,1e6,3\n")
    with pytest.raises(MeasurementError, match=r"line 3: column amplitude_v: .* must be <= 1000 V, got 1e\+06 V"):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s\na,130,30,1e300\n")
    with pytest.raises(
        MeasurementError, match=r"line 2: column velocity_mm_s: must be within 100000 mm/s, got 1e\+300"
    ):
        measurements.load(d)
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s,surface\na,130,30,3,metal\nb,130,30,3,ice\n")
    with pytest.raises(MeasurementError, match="line 3: column surface: unknown surface 'ice'; known: .*wood"):
        measurements.load(d)


def test_a_condition_whose_drive_no_step_resolves_is_named_before_anything_is_simulated(tmp_path, capsys):
    d = _set(tmp_path, "condition,frequency_hz,amplitude_v,velocity_mm_s\na,110,30,2\nfast,1e9,30,1\n")
    (tmp_path / "kept").mkdir()
    for out in (tmp_path / "new" / "report", tmp_path / "kept"):
        assert main(["diagnose", str(d), "--out", str(out)]) == 2  # (was: a run of 2e9 edges a second)
        err = capsys.readouterr().err.strip()
        assert "conditions.csv: condition fast: frequency_hz 1e+09 Hz cannot be resolved with time step" in err, err
    assert not (tmp_path / "new").exists(), "the failed run left the directories it made"
    assert (tmp_path / "kept").is_dir(), "a directory that was there before is the user's"
    from microwalk_ros.core.actuation import tripod
    from microwalk_ros.core.batch import forward_speeds
    from microwalk_ros.core.robot import RunParams
    from microwalk_ros.io.config import surface

    cfg = load_robot("proto_80mm")
    with pytest.raises(ValueError, match="robot 1: frequency 20000 Hz cannot be resolved with time step 0.0001 s"):
        run = RunParams(surface("wood"), time_step_s=1e-4)
        forward_speeds([cfg.params] * 2, run, [tripod(30, 100), tripod(30, 20000)], 0.2, 0.1)


def test_every_effect_changes_the_model_and_rejects_out_of_bounds_values():
    cfg = load_robot("proto_80mm")
    num = Numerics(duration_s=1.5, transient_s=0.4)
    base = simulate(cfg, Condition(120, 35), num)[0].forward_velocity_mm_s
    strong = {
        "chassis_mode": "frequency_hz=130,gain=2",
        "piezo_nonlinearity": "alpha_per_v=-0.02",
        "foot_adhesion": "pulloff_force_mn=5",
        "ground_compliance": "stiffness_ratio=1",
        "uneven_loading": "middle_height_change_um=-150",
        "tether_drag": "pull_per_weight=0.035",
        "leg_damping": "scale_at_resonance=3",
        "leg_stiffness": "scale=1.15",
    }
    # at 120 Hz the speed hardly depends on the legs' resonance; below it, much
    where = {"leg_stiffness": Condition(100, 30)}
    bases = {
        Condition(120, 35): base,
        Condition(100, 30): simulate(cfg, Condition(100, 30), num)[0].forward_velocity_mm_s,
    }
    for name in BUILTIN:
        effect = parse_effect(f"{name}:{strong[name]}")
        cond = where.get(name, Condition(120, 35))
        v = simulate(cfg, cond, num, effects=[effect])[0].forward_velocity_mm_s
        assert abs(v - bases[cond]) > 0.05 * abs(bases[cond]), name
    with pytest.raises(ValueError, match=r"tether_drag: pull_per_weight = 0.5 outside \[0, 0.06\]"):
        parse_effect("tether_drag:pull_per_weight=0.5")
    with pytest.raises(ValueError, match="unknown effect 'gravity_waves'"):
        parse_effect("gravity_waves")


def test_user_defined_effect_works_in_simulate_and_diagnose(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(PLUGINS)
    assert (
        main(
            [
                "simulate",
                "--duration",
                "1.5",
                "--frequency",
                "110",
                "--json",
                "--effect",
                "my_effects:AmplitudeScale:factor=0.5",
            ]
        )
        == 0
    )
    half = json.loads(capsys.readouterr().out)["forward_velocity_mm_s"]
    assert main(["simulate", "--duration", "1.5", "--frequency", "110", "--json"]) == 0
    full = json.loads(capsys.readouterr().out)["forward_velocity_mm_s"]
    assert half < 0.5 * full
    # a set measured with a miscalibrated amplifier: the plug-in explains it
    cfg = load_robot("proto_80mm")
    eff = parse_effect("my_effects:AmplitudeScale:factor=0.7")
    rows = []
    for k, (f, a) in enumerate((f, a) for f in (100, 110, 120, 130) for a in (25, 35, 45)):
        v = simulate(cfg, Condition(f, a), Numerics(duration_s=1.5, transient_s=0.4), effects=[eff])[0]
        rows.append(
            {
                "condition": f"c{k}",
                "frequency_hz": f,
                "amplitude_v": a,
                "velocity_mm_s": round(v.forward_velocity_mm_s, 4),
                "velocity_std_mm_s": 0.05,
            }
        )
    measurements.write(tmp_path / "amp", "proto_80mm", "wood", "amplifier at 70 %", rows)
    out = tmp_path / "diag"
    assert (
        main(
            [
                "diagnose",
                str(tmp_path / "amp"),
                "--out",
                str(out),
                "--effect",
                "my_effects:AmplitudeScale",
                "--effect",
                "tether_drag",
            ]
        )
        == 0
    )
    rep = json.loads((out / "report.json").read_text())
    assert rep["format"] == "microwalk-diagnosis/1"
    assert rep["verdict"]["effect"] == "amplitude_scale"
    assert rep["effects"][0]["params"]["factor"] == pytest.approx(0.7, abs=0.1)
    assert (out / "report.md").read_text().startswith("# Sim-to-real diagnosis")
    assert (out / "speed.png").exists() and (out / "residuals.png").exists()
    model = yaml.safe_load((out / "model.yaml").read_text())
    assert (
        model["effects"][0]["name"] == "my_effects:AmplitudeScale" or model["effects"][0]["name"] == "amplitude_scale"
    )


def test_predict_with_a_corrected_model(tmp_path, capsys):
    """predict simulates the model's effects on the surface of the set it was diagnosed on,
    at each drive's converged step (and says which), and passes the rows' own columns
    through (a measured speed to compare with, say)."""
    model = tmp_path / "model.yaml"
    model.write_text(
        yaml.safe_dump(
            {
                "format": "microwalk-model/1",
                "robot": "proto_80mm",
                "surface": "metal",
                "effects": [{"name": "tether_drag", "params": {"pull_per_weight": 0.023}}],
            }
        )
    )
    conds = tmp_path / "new.csv"
    conds.write_text("condition,frequency_hz,amplitude_v,velocity_mm_s\nn1,110,30,2.5\nn2,120,40,\n")
    out = tmp_path / "pred.csv"
    assert main(["predict", "--model", str(model), "--conditions", str(conds), "--out", str(out), "--mc", "3"]) == 0
    cfg = load_robot("proto_80mm")
    fast = sorted(f"{1e6 * cfg.fast_step_s(f):.3g}" for f in (110, 120))
    assert f"each drive's converged step: {fast[0]}-{fast[1]} us" in capsys.readouterr().out
    rows = list(csv.DictReader(open(out)))
    assert [(r["condition"], r["velocity_mm_s"]) for r in rows] == [("n1", "2.5"), ("n2", "")]
    plain = tmp_path / "plain.csv"
    args = ["predict", "--model", "proto_80mm", "--conditions", str(conds), "--mc", "3", "--surface", "metal"]
    assert main([*args, "--out", str(plain)]) == 0
    dragged = [float(r["predicted_velocity_mm_s"]) for r in rows]
    free = [float(r["predicted_velocity_mm_s"]) for r in csv.DictReader(open(plain))]
    assert all(d < f for d, f in zip(dragged, free, strict=True))
    assert all(float(r["predicted_velocity_std_mm_s"]) > 0 for r in rows)
    on_wood = tmp_path / "wood.csv"
    assert main([*args[:-1], "wood", "--out", str(on_wood)]) == 0  # the model's surface made a difference
    assert [float(r["predicted_velocity_mm_s"]) for r in csv.DictReader(open(on_wood))] != free


@pytest.mark.parametrize(
    "table, extra, message",
    [
        ("condition,frequency_hz,amplitude_v\n", [], r"new.csv: no condition rows"),
        ("condition,frequency\nn1,110\n", [], r"new.csv: line 1: missing required column\(s\) frequency_hz"),
        ("frequency_hz,amplitude_v,duty\n110,30,0.5\n110,30,1.5\n", [], r"line 3: column duty: must be in \(0, 1\)"),
        ("frequency_hz,amplitude_v,gait\n110,30, \n110,30,trot\n", [], r"line 3: column gait: unknown gait 'trot'"),
        ("frequency_hz,amplitude_v,surface\n110,30,ice\n", [], r"line 2: column surface: unknown surface 'ice'"),
        ("frequency_hz,amplitude_v\n110,30\n", ["--surface", "ice"], r"unknown surface 'ice'; known: .*wood"),
        ("frequency_hz,amplitude_v\n110,30\n", ["--mc", "1"], r"--mc must be an integer from 2 to 10000, got 1"),
        (
            "frequency_hz,amplitude_v\n110,30\n1e9,30\n",
            [],
            r"new.csv: row 2: frequency_hz 1e\+09 Hz cannot be resolved",
        ),
    ],
)
def test_predict_rejects_bad_conditions_in_one_line(tmp_path, capsys, table, extra, message):
    conds = tmp_path / "new.csv"
    conds.write_text(table)
    out = tmp_path / "pred.csv"
    assert main(["predict", "--model", "proto_80mm", "--conditions", str(conds), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(message, err), err
    assert not out.exists()


def test_paper_measurements_are_diagnosed(tmp_path, figure):
    """The paper's own set, with the fits' shortcut (coarse step, short window) and without it
    (``--converged-fits``): the shortcut must not change the gap or the verdict."""
    paper = REPO / "data" / "paper_measurements" / "proto_80mm"
    reports = {}
    for name, extra in (("default", []), ("converged", ["--converged-fits"])):
        assert main(["diagnose", str(paper), "--out", str(tmp_path / name), *extra]) == 0
        reports[name] = json.loads((tmp_path / name / "report.json").read_text())
    rep = reports["default"]
    figure("the paper's 80 mm set: gap p-value", rep["gap"]["p_value"])
    figure(
        f"the paper's 80 mm set: verdict {rep['verdict']['effect']}, first ranked {rep['effects'][0]['name']}, "
        "its held-out shrink",
        rep["effects"][0]["heldout_shrink"],
    )
    # the 80 mm robot's forward bending ratio was identified on these very speeds (Fig. 9's ~3 mm/s,
    # microwalk identify): in-sample, no significant gap is left and nothing is named
    assert rep["gap"]["p_value"] > 0.05 and rep["verdict"]["effect"] == "none"
    cfg = load_robot("proto_80mm")
    numerics = rep["numerics"]  # each drive's converged step, the fits over a shorter window: small correction
    steps = [cfg.fast_step_s(c["frequency_hz"]) for c in rep["gap"]["per_condition"]]
    assert numerics["gap_time_steps_s"] == pytest.approx(steps) and "fallback" not in numerics
    assert numerics["fit_duration_s"] < numerics["gap_duration_s"]
    converged = reports["converged"]
    numerics = converged["numerics"]
    assert numerics["fit_time_steps_s"] == numerics["gap_time_steps_s"]
    assert numerics["fit_duration_s"] == numerics["gap_duration_s"] and "fallback" not in numerics

    # the gap is measured alike; the directed test and the corrected speeds rest on the fits,
    # so on their numerics
    def omnibus(report):
        gap = {k: v for k, v in report["gap"].items() if k != "directed"}
        gap["per_condition"] = [{k: v for k, v in c.items() if k != "corrected_mm_s"} for c in gap["per_condition"]]
        return gap

    assert omnibus(converged) == omnibus(rep)
    # without a gap, which effect ranks first (or the directed test points at) is noise on either
    # numerics; the verdict must agree
    assert converged["verdict"]["effect"] == rep["verdict"]["effect"]


def test_fits_fall_back_to_the_gaps_numerics_when_theirs_are_not_close_enough():
    """A coarse step and short window are used only where their correction is small against the spread."""
    import numpy as np

    from microwalk_ros.diagnosis.diagnose import DiagnosisSettings, _fit_numerics
    from microwalk_ros.studies.conditions import batch_speeds

    cfg = load_robot("proto_80mm")
    conds = [Condition(110, 30), Condition(130, 30)]
    num = Numerics(duration_s=1.5, transient_s=0.4, fast=True)
    nominal = batch_speeds(cfg, conds, num, [cfg.params])[:, 0]
    wide, narrow = np.full(2, 1.0), np.full(2, 1e-6)
    coarse = DiagnosisSettings(fit_step_factor=2.0)
    fit_num, correction, info = _fit_numerics(cfg, conds, num, nominal, wide, coarse)
    fast = [cfg.fast_step_s(c.frequency_hz) for c in conds]
    assert info["gap_time_steps_s"] == pytest.approx(fast) and "fallback" not in info
    assert info["fit_time_steps_s"] == pytest.approx([2 * dt for dt in fast])
    assert fit_num.transient_s == num.transient_s and fit_num.duration_s == pytest.approx(0.4 + 0.6)
    assert info["fit_duration_s"] == pytest.approx(1.0) and info["gap_duration_s"] == 1.5
    fitted = batch_speeds(cfg, conds, fit_num, [cfg.params])[:, 0]
    assert np.allclose(fitted + correction, nominal, atol=1e-6)  # the correction restores the converged speeds
    fit_num, correction, info = _fit_numerics(cfg, conds, num, nominal, narrow, coarse)
    assert fit_num == num and info["fit_time_steps_s"] == info["gap_time_steps_s"]
    assert "numerics correction" in info["fallback"] and not correction.any()
    as_gap = DiagnosisSettings(fit_step_factor=1.0, fit_average_s=None)
    same, correction, info = _fit_numerics(cfg, conds, num, nominal, wide, as_gap)
    assert same == num and not correction.any() and "fallback" not in info  # nothing to correct
    with pytest.raises(ValueError, match="fit_average_s must be > 0"):
        _fit_numerics(cfg, conds, num, nominal, wide, DiagnosisSettings(fit_average_s=0.0))


@pytest.fixture(scope="module")
def mini_benchmark(tmp_path_factory):
    """One set per hidden effect and one without (12 conditions each), diagnosed without the label."""
    out = tmp_path_factory.mktemp("bench")
    return out, benchmark.run(out, 7, seed=5, n_conditions=12)


def test_a_set_diagnosed_again_on_a_dask_cluster_without_the_result_cache_gets_the_same_report(mini_benchmark):
    """A report made here, partly from the result cache, is the one simulated afresh with the
    fits side by side on a two-worker Dask cluster, number for number."""
    import distributed

    from microwalk_ros.studies.executor import DaskExecutor

    out, res = mini_benchmark
    name = next(p["set"] for p in res["per_set"] if p["truth"] != "none")
    worker = json.loads((out / name / "report.json").read_text())
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        runner = DaskExecutor(cluster.scheduler_address)
        try:
            here = diagnose(measurements.load(out / name), settings=DiagnosisSettings(cache=False), runner=runner)
        finally:
            runner.close()
    here = json.loads(json.dumps(here))
    for report in (worker, here):
        report.pop("seconds")
        report["settings"].pop("cache")
    assert json.dumps(here, sort_keys=True) == json.dumps(worker, sort_keys=True)  # (NaN-safe)


def test_blind_benchmark_hides_labels_and_raises_few_false_alarms(mini_benchmark, figure):
    out, res = mini_benchmark
    figure(
        "mini benchmark: false alarms, gap located, the longest set (s)",
        [res["false_alarms"], res["gap_located"], res["max_seconds_per_set"]],
    )
    for a in json.loads((out / "answers.json").read_text()):  # the label never reaches what diagnose reads
        assert a["effect"] not in (out / a["set"] / "conditions.csv").read_text()
        assert a["effect"] not in (out / a["set"] / "manifest.yaml").read_text()
    assert res["false_alarms"] <= 1
    assert res["gap_located"] >= 0.8  # (the time per set is a benchmark figure, not an assertion)


@pytest.mark.xfail(
    reason="6 of 7 named, median held-out shrink 0.61: the uneven-loading set is named ground_compliance, "
    "whose held-out shrink (56 %) is that of uneven_loading (58 %) within the folds' scatter and which pays the "
    "parameter penalty for one parameter fewer, although its fit on all conditions is worse (chi-square 72 "
    "against 40)",
    strict=False,
    raises=AssertionError,
)
def test_blind_benchmark_names_effects_and_shrinks_the_heldout_gap(mini_benchmark, figure):
    _, res = mini_benchmark
    figure(
        "mini benchmark: named correctly, median held-out shrink",
        [res["named_correctly"], res["median_heldout_shrink"]],
    )
    figure("mini benchmark: truth -> verdict", ", ".join(f"{p['truth']} -> {p['verdict']}" for p in res["per_set"]))
    assert res["named_correctly"] >= 0.9, res["per_set"]
    assert res["median_heldout_shrink"] >= 0.7


def test_blind_benchmark_gap_tests_see_what_the_leg_spread_hides(mini_benchmark, figure):
    """The library's likelihood-ratio test, directed at an effect's signature, sees the tether
    set's gap far more surely than the omnibus chi-square over the leg variants' spread, names
    the tether, and raises no alarm on the set without an effect."""
    out, _ = mini_benchmark
    gaps = {
        a["effect"]: json.loads((out / a["set"] / "report.json").read_text())["gap"]
        for a in json.loads((out / "answers.json").read_text())
    }
    tether, none = gaps["tether_drag"], gaps["none"]
    figure(
        "mini benchmark: tether set omnibus p, directed p; set without effect omnibus p, directed p",
        [tether["p_value"], tether["directed"]["p_value"], none["p_value"], none["directed"]["p_value"]],
    )
    assert tether["directed"]["p_value"] < min(0.01, 0.1 * tether["p_value"])
    assert tether["directed"]["effect"] == "tether_drag" and tether["significant"]
    assert none["directed"]["p_value"] > 0.05 and not none["significant"]


def test_heldout_judgment_discounts_what_the_robots_own_legs_explain():
    """A robot that is only a leg draw leaves nothing to judge; an effect the legs hide in the
    held-out region (stronger legs cancelling a tether where they scatter most) is credited,
    though the raw held-out residual prefers the nominal robot there."""
    from microwalk_ros.diagnosis.diagnose import _HeldOut

    legs = np.array([0.2, 0.25, 0.3, 0.35, 1.5, 1.6])  # a leg draw's speed change, largest near resonance
    cov = np.diag(np.full(6, 0.03**2)) + np.outer(legs, legs)
    held = np.array([False, False, False, False, True, True])
    fold = _HeldOut.of("near resonance", held, cov)
    nominal = np.array([1.5, 2.0, 2.5, 3.0, 4.0, 4.2])
    stronger = nominal + 0.8 * legs  # stronger legs, no effect: 1.2-1.3 mm/s off near resonance
    assert np.abs(fold.left(stronger, nominal)).max() < 0.05
    tether = nominal - 0.6
    meas = tether + 0.4 * legs  # a tether on stronger legs: near resonance it looks like nothing
    assert np.linalg.norm((meas - nominal)[held]) < np.linalg.norm((meas - tether)[held])  # raw: blames the tether
    assert np.linalg.norm(fold.left(meas, tether)) < 0.1 * np.linalg.norm(fold.left(meas, nominal))


def test_robot_stiffness_null_scales_every_leg_s_stiffness_within_its_bound():
    """The stiffness null stiffens (or softens) every leg's modes by one factor, checks its
    bound, and diagnosis bounds it by three spreads of the legs' mean (5 % a leg, six legs)."""
    from microwalk_ros.diagnosis.diagnose import _robot_draw
    from microwalk_ros.studies.effects import RobotGain, RobotStiffness

    cfg, num, cond = load_robot("proto_80mm"), Numerics(duration_s=1.5, transient_s=0.4), Condition(110, 30)
    null = RobotStiffness(0.06)
    exp = null.apply(experiment(cfg, cond, num), {"scale": 0.95})
    assert np.allclose(exp.robot.first_mode_stiffness_per_mass, 0.95 * cfg.params.first_mode_stiffness_per_mass)
    with pytest.raises(ValueError, match="scale"):
        null.check({"scale": 1.07})
    with pytest.raises(ValueError, match="bound"):
        RobotStiffness(0.0)
    gain, stiffness = _robot_draw(cfg, DiagnosisSettings())
    assert isinstance(gain, RobotGain) and isinstance(stiffness, RobotStiffness)
    assert stiffness.bounds()[0] == pytest.approx((1 - 0.15 / np.sqrt(6), 1 + 0.15 / np.sqrt(6)))


def test_robot_gain_nuisance_scales_every_leg_and_is_found_again_from_its_spec():
    """The gain nuisance diagnosis fits beside an effect: it scales each leg's actuator gain,
    checks its bound, changes the gait (not monotonically: 110 Hz / 30 V slows at +10 %), and
    model.yaml's spec resolves to it."""
    import numpy as np

    from microwalk_ros.studies.effects import RobotGain, resolve

    cfg, num, cond = load_robot("proto_80mm"), Numerics(duration_s=1.5, transient_s=0.4), Condition(110, 30)
    gain = resolve(RobotGain(0.12).spec)
    assert isinstance(gain, RobotGain) and gain.spec == "microwalk_ros.studies.effects:RobotGain"
    exp = gain.apply(experiment(cfg, cond, num), {"scale": 1.1})
    assert np.allclose(exp.robot.actuator_gain_m_s2_per_v, 1.1 * cfg.params.actuator_gain_m_s2_per_v)
    with pytest.raises(ValueError, match="scale"):
        RobotGain(0.12).check({"scale": 1.2})
    with pytest.raises(ValueError, match="bound"):
        RobotGain(1.0)
    scaled = simulate(cfg, cond, num, effects=[(gain, {"scale": 1.1})])[0].forward_velocity_mm_s
    assert scaled != pytest.approx(simulate(cfg, cond, num)[0].forward_velocity_mm_s, rel=0.02)


@pytest.mark.parametrize(("scale", "named"), [(1.05, "none"), (1.3, "leg_stiffness")])
def test_legs_stiffer_by_what_a_leg_draw_gives_are_no_effect(tmp_path, scale, named, figure):
    """Legs 5 % stiffer on average lie within the robot's own leg draw (5 % a leg over six:
    +-6.1 % at three spreads of their mean): no gap is claimed, not even by the test
    directed at ``leg_stiffness`` (without the stiffness null its p-value is 0.17 here, and
    a seed's gap-free robot scored p = 5e-4 and was called unexplained); legs 30 % stiffer
    are named."""
    from microwalk_ros.diagnosis.report import markdown
    from microwalk_ros.studies.conditions import batch_speeds
    from microwalk_ros.studies.effects import LegStiffness, RobotStiffness

    cfg = load_robot("proto_80mm")
    conds = [Condition(f, a) for f in benchmark.OTHER_FREQUENCIES_HZ for a in benchmark.OTHER_AMPLITUDES_V]
    num = Numerics(duration_s=2.0, transient_s=0.5)
    true = batch_speeds(cfg, conds, num, [cfg.params], [(LegStiffness(), {"scale": scale})])[:, 0]
    std = 0.06 * np.abs(true) + 0.05
    measured = true + np.random.default_rng(0).standard_normal(len(true)) * std
    rows = measurements.speed_rows(conds, measured, std * np.sqrt(5), 5)  # five trials' spread
    measurements.write(tmp_path, "proto_80mm", "wood", "legs stiffer by one factor", rows)
    report = diagnose(measurements.load(tmp_path))
    gap = report["gap"]
    figure(f"legs x{scale}: omnibus p, directed p", [gap["p_value"], gap["directed"]["p_value"]])
    assert report["verdict"]["effect"] == named
    if named == "none":
        assert gap["directed"]["p_value"] > 0.5
        assert report["robot_nulls"]["robot_stiffness"]["params"]["scale"] == pytest.approx(scale, abs=0.015)
    # the report says what each null is, in the words its class gives
    assert report["robot_nulls"]["robot_stiffness"]["meaning"] == RobotStiffness.meaning
    assert f"robot_stiffness, {RobotStiffness.meaning}, alone" in markdown(report)
    if named == "none":  # without the nulls the directed test is measured from the nominal robot alone
        alone = diagnose(measurements.load(tmp_path), settings=DiagnosisSettings(robot_nulls=False))
        assert alone["robot_nulls"] == {}
        assert alone["gap"]["directed"]["p_value"] < gap["directed"]["p_value"]
        figure(f"legs x{scale}, no robot nulls: directed p", alone["gap"]["directed"]["p_value"])


def test_combination_splits_its_parameters_and_applies_both():
    from microwalk_ros.studies.effects import Combination, resolve

    pair = Combination([resolve("piezo_nonlinearity"), resolve("tether_drag")])
    assert list(pair.params) == ["piezo_nonlinearity.alpha_per_v", "tether_drag.pull_per_weight"]
    values = {"piezo_nonlinearity.alpha_per_v": -0.02, "tether_drag.pull_per_weight": 0.023}
    assert [(e.name, v) for e, v in pair.parts(values)] == [
        ("piezo_nonlinearity", {"alpha_per_v": -0.02}),
        ("tether_drag", {"pull_per_weight": 0.023}),
    ]
    cfg, num, cond = load_robot("proto_80mm"), Numerics(duration_s=1.5, transient_s=0.4), Condition(110, 40)
    both = simulate(cfg, cond, num, effects=[(pair, values)])[0].forward_velocity_mm_s
    one_by_one = simulate(cfg, cond, num, effects=pair.parts(values))[0].forward_velocity_mm_s
    assert both == pytest.approx(one_by_one, rel=1e-12)
    with pytest.raises(ValueError, match="two or more different effects"):
        Combination([resolve("tether_drag"), resolve("tether_drag")])


def test_fits_search_a_stiffness_ratio_on_a_log_scale_and_find_it():
    """A ratio spanning decades is searched evenly in its logarithm: on [0.3, 50], a ground of
    2 leg stiffnesses (which softens the legs by a third) is found within 10 % with the default
    budget of a single fit; searched linearly, the first grid step alone is 12.4."""
    import math

    import numpy as np

    from microwalk_ros.diagnosis.diagnose import _fit
    from microwalk_ros.studies.effects import Combination, Effect, GroundCompliance, resolve

    ground = GroundCompliance()  # its stiffness ratio on a log scale, its loss factor linear
    assert ground.from_unit([0.5, 0.5]) == pytest.approx((math.sqrt(0.3 * 50.0), 0.5))
    assert ground.to_unit(ground.from_unit([0.3, 0.2])) == pytest.approx([0.3, 0.2])
    pair = Combination([ground, resolve("tether_drag")])
    assert pair.from_unit([0.5, 0.0, 0.5]) == pytest.approx((math.sqrt(15.0), 0.0, 0.03))

    class Stiffness(GroundCompliance):  # the ratio alone
        params = {"stiffness_ratio": GroundCompliance.params["stiffness_ratio"]}

    effect = Stiffness()

    class Softened:  # the speeds a ground stiffness ratio gives: the legs' stiffness scale r / (1 + r)
        def __init__(self):
            self.effect = effect

        def speeds(self, theta, mask=None):
            v = np.full(6, 3.0 * theta[0] / (1.0 + theta[0]))
            return v if mask is None else v[mask]

        def dense(self):  # changes the legs, not the amplitude: no amplitude table
            return None

    meas = Softened().speeds((2.0,))
    best, _, evaluated = _fit(Softened(), meas, np.eye(6) * 0.01, np.ones(6, bool), budget=12)
    assert best[0] == pytest.approx(2.0, rel=0.1)
    assert len(evaluated) <= 12

    class Bad(Effect):
        name = "bad"
        params = {"ratio": (0.0, 10.0, 1.0, "1", "")}
        log_scale = frozenset({"ratio"})

    with pytest.raises(ValueError, match="ratio is fitted on a log scale and needs a lower bound > 0"):
        Bad().to_unit([1.0])


def test_amplitude_only_effects_are_searched_on_a_table_of_speeds_over_amplitude():
    """Chassis mode and piezo nonlinearity only rescale the drive amplitude, so diagnosis finds
    their starts on a table of the nominal robot's speeds over amplitude: exact at its levels,
    interpolated between them; an effect that changes anything else has no such scale."""
    import numpy as np

    from microwalk_ros.diagnosis.diagnose import AMPLITUDE_RATIO, _AmplitudeTable
    from microwalk_ros.studies.conditions import batch_speeds
    from microwalk_ros.studies.effects import Combination, RobotGain, resolve

    cfg, cond = load_robot("proto_80mm"), Condition(120, 40)
    chassis, piezo = resolve("chassis_mode"), resolve("piezo_nonlinearity")
    cv = chassis.check({"frequency_hz": 150.0, "gain": 2.0, "damping_ratio": 0.1})
    pv = piezo.check({"alpha_per_v": -0.02})
    num = Numerics(duration_s=0.6, transient_s=0.2)
    applied = experiment(cfg, cond, num, effects=[(chassis, cv)]).condition.amplitude_v
    assert applied == pytest.approx(40.0 * chassis.amplitude_scale(cond, cv))
    pair = Combination([chassis, piezo])
    both = {f"chassis_mode.{k}": v for k, v in cv.items()} | {"piezo_nonlinearity.alpha_per_v": -0.02}
    assert 40.0 * pair.amplitude_scale(cond, both) == pytest.approx(
        experiment(cfg, cond, num, effects=[(chassis, cv), (piezo, pv)]).condition.amplitude_v
    )
    with_tether = Combination([chassis, resolve("tether_drag")])
    assert with_tether.amplitude_scale(cond, with_tether.defaults()) is None
    assert resolve("foot_adhesion").amplitude_scale(cond, {"pulloff_force_mn": 1.0}) is None
    gain = RobotGain(0.1)  # force = gain x voltage: with no offset, a gain scale is an amplitude scale
    assert gain.amplitude_scale(cond, {"scale": 1.05}) == 1.05
    assert gain.amplitude_scale(Condition(120, 40, offset_v=5.0), {"scale": 1.05}) is None
    scaled_gain = simulate(cfg, cond, num, effects=[(gain, {"scale": 1.05})])[0].forward_velocity_mm_s
    scaled_drive = simulate(cfg, Condition(120, 42), num)[0].forward_velocity_mm_s
    assert scaled_gain == pytest.approx(scaled_drive, rel=1e-6)

    conds = [Condition(110, 30), Condition(130, 20)]
    table = _AmplitudeTable(cfg, conds, num, 0.0)
    level = AMPLITUDE_RATIO**2
    at_level = table.speeds(np.full((1, 2), level))[0]
    simulated = batch_speeds(cfg, [Condition(110, 30 * level), Condition(130, 20 * level)], num, [cfg.params])[:, 0]
    assert at_level == pytest.approx(simulated, rel=1e-9)
    lo, hi = table.speeds(np.array([[AMPLITUDE_RATIO] * 2, [AMPLITUDE_RATIO**3] * 2]))
    between = table.speeds(np.full((1, 2), AMPLITUDE_RATIO**2.5))[0]
    assert np.all((between - at_level) * (between - hi) <= 1e-12)
    assert set(table.levels) <= {0, 1, 2, 3, 4}  # simulated only where a query needs them


def test_intervals_reach_to_the_nearest_rejected_values():
    """An optimum whose neighbours were never tried is not reported as pinned down: the interval
    reaches out to the nearest evaluated value the likelihood ratio rejects, or to the bound."""
    from microwalk_ros.diagnosis.diagnose import _intervals
    from microwalk_ros.studies.effects import resolve

    piezo = resolve("piezo_nonlinearity")  # -0.025 to 0.025 1/V, linear
    lone_optimum = [((0.0,), 0.0), ((-0.0125,), 50.0), ((0.0125,), 60.0)]
    intervals, ident = _intervals(piezo, (0.0,), lone_optimum, 3.84)
    assert intervals["alpha_per_v"] == pytest.approx([-0.0125, 0.0125]) and ident["alpha_per_v"]
    flat = [((0.0,), 0.0), ((-0.0125,), 1.0), ((0.0125,), 2.0)]
    intervals, ident = _intervals(piezo, (0.0,), flat, 3.84)
    assert intervals["alpha_per_v"] == pytest.approx([-0.025, 0.025]) and not ident["alpha_per_v"]
    chassis = resolve("chassis_mode")  # a point rejected for another parameter brackets nothing
    b = chassis.bounds()
    mid = tuple(0.5 * (lo + hi) for lo, hi in b)
    other = (b[0][0], b[1][1], mid[2])
    intervals, _ = _intervals(chassis, mid, [(mid, 0.0), (other, 40.0)], 3.84)
    assert intervals["frequency_hz"] == pytest.approx(list(b[0]))


@pytest.mark.xfail(
    reason="on the two-axis 80 mm robot the tether half is fitted at 0.017 of the weight against 0.027 and "
    "predicts the held-out regions worse than the nominal robot (shrink -38 %): the verdict names the piezo "
    "nonlinearity alone",
    strict=False,
    raises=AssertionError,
)
def test_a_hidden_pair_is_named_and_its_model_predicts(tmp_path):
    """Gain nonlinearity and a tether together: the pair beats either alone on held-out regions,
    the verdict names it, and model.yaml carries both effects for predict."""
    from microwalk_ros.diagnosis import report
    from microwalk_ros.diagnosis.diagnose import diagnose
    from microwalk_ros.studies.effects import resolve

    (answer,) = benchmark.generate(tmp_path, 1, 7, 12, labels=["piezo_nonlinearity+tether_drag"])
    names = ("piezo_nonlinearity", "tether_drag", "ground_compliance")
    rep = diagnose(measurements.load(tmp_path / answer["set"]), [resolve(n) for n in names])
    assert set(rep["verdict"]["effect"].split("+")) == {"piezo_nonlinearity", "tether_drag"}
    singles = {e["name"]: e["heldout_shrink"] for e in rep["effects"]}
    margin = rep["settings"]["pair_margin"]
    assert rep["verdict"]["heldout_shrink"] >= max(singles["piezo_nonlinearity"], singles["tether_drag"]) + margin
    report.write(rep, tmp_path / "out")
    robot, effects, surface = report.load_model(tmp_path / "out" / "model.yaml")
    assert robot == "proto_80mm" and {e.name for e, _ in effects} == {"piezo_nonlinearity", "tether_drag"}
    assert surface == "wood"


@pytest.mark.xfail(
    reason="on the two-axis 80 mm robot this chassis-mode set (seed 2) is refused (unexplained), so there is no "
    "corrected model to set against the trace",
    strict=False,
    raises=AssertionError,
)
def test_traces_give_spectra_and_the_corrected_model_matches_them_better(tmp_path):
    """A set with a vibrometer-like trace (a bag of a robot with a hidden chassis mode): the
    report sets its spectrum against the nominal and the corrected model's, and the corrected
    foot amplitude is closer to the measured one; a broken trace fails at once, naming it."""
    from microwalk_ros.diagnosis.diagnose import diagnose
    from microwalk_ros.studies.effects import resolve

    hidden = "chassis_mode:frequency_hz=160,gain=2,damping_ratio=0.1"
    (answer,) = benchmark.generate(tmp_path, 1, 2, 12, labels=["chassis_mode"])
    set_dir = tmp_path / answer["set"]
    argv = ["simulate", "--frequency", "130", "--amplitude", "30", "--duration", "1", "--sample-rate", "2000"]
    assert main(argv + ["--effect", hidden, "--out", str(set_dir / "trace130")]) == 0
    rows = list(csv.DictReader(open(set_dir / "conditions.csv")))
    for r in rows:
        traced = (float(r["frequency_hz"]), float(r["amplitude_v"])) == (130.0, 30.0)
        r["trace"] = "trace130" if traced else ""
        r["foot_z_amplitude_um"] = "120" if traced else ""  # a measured amplitude, another quantity
    with open(set_dir / "conditions.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    rep = diagnose(measurements.load(set_dir), [resolve("chassis_mode"), resolve("tether_drag")])
    assert rep["verdict"]["effect"] == "chassis_mode"
    foot = next(t for t in rep["traces"] if t["signal"] == "foot_z")
    assert foot["measured"]["peak_hz"] == pytest.approx(130.0, abs=2.0)  # the legs follow the drive
    m, n, c = (foot[k]["rms_um"] for k in ("measured", "nominal", "corrected"))
    assert abs(c - m) < abs(n - m)
    shares = {b["band"].split(" (")[0]: b["share"] for b in foot["bands"]}
    assert sum(shares.values()) == pytest.approx(1.0)
    assert max(shares, key=shares.get) == "drive"  # a stronger response at the drive frequency
    assert foot["gait_phase"]["contact"] + foot["gait_phase"]["flight"] == pytest.approx(1.0)
    assert 0.0 <= foot["gait_phase"]["contact"] <= 1.0
    (obs,) = rep["observables"]
    assert obs["foot_z_amplitude_um"]["measured"] == 120.0 and obs["foot_z_amplitude_um"]["nominal"] > 0
    quantities = {q["quantity"]: q for q in rep["where_quantity"]}
    assert quantities["foot_z_amplitude_um"]["conditions"] == 1
    assert sum(q["share"] for q in quantities.values()) == pytest.approx(1.0)
    from microwalk_ros.diagnosis import report

    report.write(rep, tmp_path / "out")
    assert (tmp_path / "out" / "spectra.png").stat().st_size > 0
    assert all("spectra" not in t for t in json.loads((tmp_path / "out" / "report.json").read_text())["traces"])
    assert all(r["corrected_mm_s"] is not None for r in rep["gap"]["per_condition"])
    (set_dir / "trace130" / "trace130_0.mcap").write_bytes(b"not an mcap file")
    assert main(["diagnose", str(set_dir), "--out", str(tmp_path / "bad")]) == 2


@pytest.fixture(scope="module")
def other_form_benchmark(tmp_path_factory):
    """Four paper-sized sets whose hidden effects are mechanisms in forms of their own
    (a chassis mode moving front and rear legs against the middle ones, a saturating piezo,
    a wetted surface) and one without; spreads estimated from 3-5 noisy trials."""
    out = tmp_path_factory.mktemp("other")
    return out, benchmark.run(out, 4, seed=3, kind="other")


def test_other_form_benchmark_hides_its_truth_and_raises_no_false_alarm(other_form_benchmark, figure):
    """Truth the library did not generate: the set without an effect raises no alarm, and
    neither the label nor the withheld conditions reach diagnose."""
    out, res = other_form_benchmark
    figure(
        "other-form mini benchmark: truth -> verdict",
        ", ".join(f"{p['truth']} -> {p['verdict']}" for p in res["per_set"]),
    )
    figure("other-form mini benchmark: right, median withheld shrink", [res["right"], res["median_withheld_shrink"]])
    answers = json.loads((out / "answers.json").read_text())
    for a in answers:
        shown = (out / a["set"] / "conditions.csv").read_text()
        assert a["effect"] not in shown and a["expected"] not in (out / a["set"] / "manifest.yaml").read_text()
        rows = list(csv.DictReader(open(out / a["set"] / "conditions.csv")))
        visible = {(float(r["frequency_hz"]), float(r["amplitude_v"])) for r in rows}
        assert not visible & {(w["frequency_hz"], w["amplitude_v"]) for w in a["withheld"]}
        assert len(rows) == benchmark.OTHER_VISIBLE and 3 <= int(rows[0]["n_trials"]) <= 5
    assert res["false_alarms"] == 0


@pytest.mark.xfail(
    reason="with each mean's error read as its trials' spread over sqrt(n_trials), the chassis set is named "
    "with a restitution-loss partner (chassis_mode+foot_adhesion at no pull-off; its corrected model predicts "
    "the withheld conditions 58 % better) and the saturating piezo set's gap is not significant once the "
    "chi-square is calibrated (none): right 2 of 4",
    strict=False,
    raises=AssertionError,
)
def test_other_form_benchmark_names_the_mechanisms(other_form_benchmark):
    _, res = other_form_benchmark
    assert res["right"] >= 0.75, res["per_set"]


def test_other_form_benchmark_s_corrected_models_predict_withheld_conditions_better(other_form_benchmark, figure):
    _, res = other_form_benchmark
    assert res["median_withheld_shrink"] > 0.0, res["per_set"]


def test_a_report_that_cannot_be_written_leaves_the_directory_as_it_was(tmp_path, monkeypatch):
    """A full disk while the report is written: the previous report stays whole, nothing half
    written is left, and the error names the directory."""
    import errno

    from microwalk_ros.diagnosis import report

    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.json").write_text('{"previous": true}')

    def full_disk(rep, where):
        (where / "report.json").write_text("{")  # a first file, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(report, "_write_files", full_disk)
    with pytest.raises(OSError, match=r"rep: cannot write the report \(No space left on device\)"):
        report.write({"verdict": {"effect": "none"}}, out)
    assert sorted(p.name for p in out.iterdir()) == ["report.json"]
    assert (out / "report.json").read_text() == '{"previous": true}'
