"""Global sensitivity: Sobol indices that single out what matters, files a user can read."""

import csv

import numpy as np
import pytest

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.executor import LocalExecutor
from microwalk_ros.studies.experiment import Condition, Numerics

pytest.importorskip("SALib")

from microwalk_ros.studies import sensitivity  # noqa: E402

NUM = Numerics(duration_s=1.0, transient_s=0.3, fast=True)


@pytest.fixture(scope="module")
def study():
    cfg = load_robot("proto_80mm")
    ranges = {"gain": (0.7, 1.3), "drag": (0.0, 1e-9), "cof": (0.1, 0.6)}
    return sensitivity.run_sensitivity(cfg, Condition(120, 30), NUM, ranges, 32, seed=1, progress=False)


def test_an_inert_parameter_has_no_share_and_the_actuator_gain_dominates(study, figure):
    """Near resonance the speed follows the legs' amplitude; a nano-scale air drag moves nothing."""
    fwd = next(i for i in study.indices if i.output == "forward_velocity_mm_s")
    figure("forward velocity S1 (gain, drag, cof)", fwd.s1)
    figure("forward velocity ST (gain, drag, cof)", fwd.st)
    gain, drag = fwd.parameters.index("gain"), fwd.parameters.index("drag")
    assert abs(fwd.st[drag]) < 0.01 and abs(fwd.s1[drag]) < 0.01
    assert fwd.st[gain] > 0.3 and fwd.st[gain] > 3 * fwd.st[drag]
    assert len(study.samples) == 32 * (3 + 2)


def test_the_same_seed_gives_the_same_indices_on_one_process_or_two():
    cfg = load_robot("proto_80mm")
    ranges = {"gain": (0.8, 1.2), "cor": (0.3, 0.9)}
    one = sensitivity.run_sensitivity(cfg, Condition(120, 30), NUM, ranges, 4, 2, LocalExecutor(1), progress=False)
    two = sensitivity.run_sensitivity(cfg, Condition(120, 30), NUM, ranges, 4, 2, LocalExecutor(2), progress=False)
    for a, b in zip(one.indices, two.indices, strict=True):
        assert a.output == b.output and np.array_equal(a.st, b.st) and np.array_equal(a.s1, b.s1)


def test_the_command_writes_indices_samples_and_a_plot(tmp_path, capsys):
    from microwalk_ros.cli.main import main

    out = tmp_path / "sens"
    args = ["sensitivity", "--param", "gain=0.8:1.2", "--param", "cor=0.3:0.9", "--samples", "4"]
    assert main([*args, "--duration", "1", "--transient", "0.3", "--frequency", "120", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "forward velocity: Sobol indices with 95 % confidence" in printed and "gain" in printed
    rows = list(csv.DictReader((out / "sensitivity.csv").open()))
    assert {r["parameter"] for r in rows} == {"gain", "cor"}
    assert {"S1", "S1_conf95", "ST", "ST_conf95", "low", "high"} <= set(rows[0])
    samples = list(csv.DictReader((out / "samples.csv").open()))
    assert len(samples) == 4 * 4 and "forward_velocity_mm_s" in samples[0]
    assert (out / "sensitivity.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--param", "wings=0:1"], "unknown parameter 'wings'"),
        (["--param", "gain=1.2:0.8"], "HIGH > LOW"),
        (["--param", "cor=0.5:1.5"], "lies in [0, 1]"),
        (["--param", "frequency=0:100"], "frequency must be > 0"),
        (["--param", "gain=0.8:1.2", "--param", "gain=0.9:1.1"], "names a parameter twice"),
        (["--samples", "12"], "power of 2"),
    ],
)
def test_bad_sensitivity_input_is_one_line_exit_2(tmp_path, capsys, extra, needle):
    from microwalk_ros.cli.main import main

    assert main(["sensitivity", *extra, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
