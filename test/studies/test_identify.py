"""Identification on named training checks: bounds, provenance, train/test separation, the fit itself."""

import numpy as np
import pytest
import yaml
from conftest import REPO

from microwalk_ros.cli.main import main
from microwalk_ros.io.config import ConfigError, load_robot
from microwalk_ros.studies.facts import CALIBRATED, CHECKS, SHIPPED_TRAINED, paper_results
from microwalk_ros.studies.identify import (
    EDGE_TOLERANCE,
    Parameter,
    _holding_interval,
    _joint_extent,
    _search,
    identify,
)

ROBOT = REPO / "config" / "robots" / "proto_80mm.yaml"


def test_every_check_cites_a_stated_result_and_a_shipped_robot():
    results = paper_results()
    for check in CHECKS.values():
        assert check.fact in results, check.name
        assert load_robot(check.robot).params.name == check.robot
        if check.target is not None:
            lo, hi = check.target
            assert lo < hi and check.distance([lo]) == pytest.approx(1.0) and check.distance([0.5 * (lo + hi)]) == 0.0
    assert set(SHIPPED_TRAINED) <= set(CHECKS) and set(CALIBRATED) <= set(SHIPPED_TRAINED)


def test_a_trend_cannot_train_and_a_check_cannot_both_train_and_predict():
    with pytest.raises(ValueError, match="trend"):
        identify("proto_80mm", ["legs.forward_frequency_ratio"], ["restitution_trend"])
    with pytest.raises(ValueError, match="both train and predict"):
        identify(
            "proto_80mm", ["legs.forward_frequency_ratio"], ["yz_motion_ratio_80mm"], predict=["yz_motion_ratio_80mm"]
        )
    with pytest.raises(ValueError, match="stated for proto_30mm"):
        identify("proto_80mm", ["legs.forward_frequency_ratio"], ["speed_30mm_15v"])


def test_parameters_need_an_entry_and_bounds(tmp_path):
    with pytest.raises(ConfigError, match="no such entry"):
        identify("proto_80mm", ["legs.stiffness_of_nothing"], ["yz_motion_ratio_80mm"], predict=[])
    with pytest.raises(ValueError, match="gives no bounds"):
        identify("proto_80mm", ["legs.depth"], ["yz_motion_ratio_80mm"], predict=[])
    with pytest.raises(ValueError, match="low < high"):
        Parameter.parse("legs.depth=3:1")
    with pytest.raises(ValueError, match="PATH=LOW:HIGH"):
        Parameter.parse("legs.depth=3")
    bad = tmp_path / "bad.yaml"  # a config's bounds are checked when it loads
    bad.write_text(ROBOT.read_text().replace("value: [1.0, 1.75]", "value: [1.5, 1.75]"))
    with pytest.raises(ConfigError, match="outside its bounds"):
        load_robot(bad)


def test_identify_finds_a_stated_ratio_from_a_wrong_start_and_writes_its_provenance(tmp_path):
    """Starting from a robot whose free z/y is 4 (not the paper's 10), identify the ratio on the
    simulated free foot's z/y (the check measures it in the time domain, the config identifies
    the actuation analytically: two routes that must agree)."""
    data = yaml.safe_load(ROBOT.read_text())
    data["actuator"]["vertical_over_forward"]["value"] = 4.0
    start = tmp_path / "start.yaml"
    start.write_text(yaml.safe_dump(data, sort_keys=False))
    result = identify(start, ["actuator.vertical_over_forward=2:30"], ["yz_motion_ratio_80mm"], predict=[])
    assert result.values[0] == pytest.approx(10.0, rel=0.03)
    assert result.trained[0].holds and result.predicted == ()
    # the holding interval: its edges are where the check's verdict changes, located to within
    # the tolerance, and it spans the check's +-5 % (the free ratio follows the configured one)
    lo, hi = result.holding[0]
    tol = EDGE_TOLERANCE * (30 - 2)
    assert lo <= result.values[0] <= hi
    check = CHECKS["yz_motion_ratio_80mm"]
    for value, inside in (
        (lo - 1.5 * tol, False),
        (lo + 0.5 * tol, True),
        (hi - 0.5 * tol, True),
        (hi + 1.5 * tol, False),
    ):
        data["actuator"]["vertical_over_forward"]["value"] = float(value)
        trial = tmp_path / f"trial_{value:.4f}.yaml"
        trial.write_text(yaml.safe_dump(data, sort_keys=False))
        assert check.holds(check.measure(load_robot(trial))) == inside, value
    assert 1.08 < hi / lo < 1.13  # (1.05 / 0.95 = 1.105)
    out = tmp_path / "identified.yaml"
    out.write_text(result.config_text)
    cfg = load_robot(out)
    entry = yaml.safe_load(out.read_text())["actuator"]["vertical_over_forward"]
    assert entry["source"].startswith("identified: microwalk identify on yz_motion_ratio_80mm")
    assert f"hold over [{lo:.4g}, {hi:.4g}]" in entry["source"]
    assert np.allclose(entry["value"], result.values[0])
    assert cfg.params.name == "proto_80mm"
    # everything else is the original's, source and all
    assert yaml.safe_load(out.read_text())["legs"]["first_mode_stiffness"] == data["legs"]["first_mode_stiffness"]


def test_with_correlated_parameters_the_joint_range_reaches_past_the_interval_at_the_optimum():
    """Two parameters that trade off (a holding set along a thin tilted ellipse): each one's range
    with the other free is far wider than its interval with the other at the optimum, every
    reported edge is a point where the checks hold, and it covers most of the true extent."""
    parameters = (Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0))
    major, minor = 0.45, 0.04  # the ellipse's half-axes, along and across the diagonal through (0.5, 0.45)

    def form(x) -> float:  # 1 on the ellipse
        u, w = x[0] - 0.5, x[1] - 0.45
        return ((u + w) / np.sqrt(2) / major) ** 2 + ((u - w) / np.sqrt(2) / minor) ** 2

    def inside(x) -> bool:
        return form(x) <= 1.0

    tried = []

    def distance(x) -> float:  # not quadratic: the search's model of it is only a guide
        x = np.asarray(x, dtype=float)
        d = form(x) + 0.3 * form(x) ** 2
        tried.append((x, d, inside(x), []))
        return d

    def holds(x) -> bool:
        distance(x)
        return tried[-1][2]

    best = _search(distance, parameters, None)
    holding = [_holding_interval(i, best, parameters, tried, holds) for i in range(2)]
    assert inside(best)
    true_half = np.sqrt((major**2 + minor**2) / 2)  # the ellipse's extent along either axis
    for i, centre in enumerate((0.5, 0.45)):
        lo, hi = holding[i]
        j_lo, j_hi = _joint_extent(i, best, holding, parameters, tried, distance)
        assert j_lo <= lo and hi <= j_hi
        assert hi - lo < 0.2 * (j_hi - j_lo)  # the interval at the optimum alone says little
        assert centre - true_half <= j_lo and j_hi <= centre + true_half  # an inner estimate
        assert j_hi - j_lo > 0.8 * 2 * true_half
        assert any(ok and v[i] == j_lo for v, _, ok, _ in tried) and any(ok and v[i] == j_hi for v, _, ok, _ in tried)


def test_identify_of_two_parameters_reports_each_range_with_the_other_free(tmp_path):
    """The free z/y depends on the vertical actuation, not on the forward bending ratio (each leg's
    forward actuation is set from the ratio at load): the ratio holds over its whole bounds, and each
    range with the other free contains its interval at the optimum."""
    result = identify(
        "proto_80mm", ["actuator.vertical_over_forward=5:20", "legs.forward_frequency_ratio"],
        ["yz_motion_ratio_80mm"], predict=[], grid=3,
    )  # fmt: skip
    (lo, hi), ratio = result.holding
    assert lo < 10.0 < hi and ratio == (1.0, 1.75)
    for h, j in zip(result.holding, result.holding_jointly, strict=True):
        assert j[0] <= h[0] and h[1] <= j[1]
    assert result.holding_jointly[1] == (1.0, 1.75)
    entry = yaml.safe_load(result.config_text)["actuator"]["vertical_over_forward"]
    assert "the other parameters at their identified values; with the others free, over at least" in entry["source"]
    assert result.as_dict()["parameters"][0]["training_checks_hold_over_with_the_others_free"] == list(
        result.holding_jointly[0]
    )


def test_cli_identify_reports_training_and_held_out_checks(tmp_path, capsys):
    out = tmp_path / "robot.yaml"
    code = main(
        [
            "identify", "proto_80mm", "--param", "actuator.vertical_over_forward=5:20", "--train",
            "yz_motion_ratio_80mm", "--predict", "leg_variation_effect", "--grid", "3", "--out", str(out),
        ]
    )  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0
    assert "predicted (held out):" in text and "leg_variation_effect" in text
    assert out.read_text().startswith("# proto_80mm, identified by: microwalk identify proto_80mm")
    load_robot(out)


def test_cli_facts_prints_each_check_with_its_role(capsys):
    assert main(["facts", "--check", "yz_motion_ratio_80mm", "--check", "unloaded_feet_in_contact"]) == 0
    text = capsys.readouterr().out
    assert "trained    yz_motion_ratio_80mm" in text and "predicted  unloaded_feet_in_contact" in text
    assert main(["facts", "--check", "no_such_check"]) == 2
