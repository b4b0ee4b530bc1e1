"""The ``microwalk`` command: summaries, bags and one-line errors with exit code 2."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from microwalk_ros.cli.main import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "microwalk_ros.cli.main", *args], capture_output=True, text=True, timeout=600
    )


@pytest.mark.parametrize(
    "args,needle",
    [
        (["simulate", "--robot", "no_such_robot"], "unknown robot 'no_such_robot'"),
        (["simulate", "--duration", "-1"], "--duration must be a finite number > 0"),
        (["simulate", "--dt", "1e-300"], "--dt must be within 1e-08-0.01 s, got 1e-300"),
        (["simulate", "--robot", ""], "robot: a config name (mm_scale, proto_30mm, proto_80mm) or a robot YAML"),
        (["simulate", "--robot", "r" * 5000], "unknown robot 'rrrr"),
        (["simulate", "--frequency", "20000"], "cannot be resolved with time step"),
        (["simulate", "--surface", "ice"], "unknown surface 'ice'; known: metal, wood"),
        (["simulate", "--plot", "run.txt"], "--plot run.txt: give a .png, .pdf or .svg file"),
        (["simulate", "--modes", "0"], "--modes must be an integer from 1 to 8, got 0"),
        (["figures", "--out", "/tmp/x", "--mc", "100000000"], "--mc must be an integer from 0 to 10000, got 100000000"),
        (["figures", "--out", "/tmp/x", "--duration", "inf"], "--duration must be a finite number > 0, got inf"),
        (["figures", "--out", "/tmp/x", "--seed", "-5"], "--seed must be an integer >= 0, got -5"),
        (["simulate", "--seed", "-3"], "--seed must be an integer >= 0, got -3"),
        (["simulate", "--seed", "two"], "--seed must be an integer >= 0, got 'two'"),
        (
            ["sweep", "--vary", "frequency=100:110:10", "--mc", "-1", "--out", "/tmp/x"],
            "--mc must be an integer from 0 to 10000",
        ),
        (
            ["sweep", "--vary", "frequency=100:110:10", "--workers", "0", "--out", "/tmp/x"],
            "--workers must be an integer from 1 to 1024",
        ),
        (["diagnose-benchmark", "--sets", "0", "--out", "/tmp/x"], "--sets must be an integer from 1 to 10000, got 0"),
        (["diagnose", "/tmp", "--mc", "1", "--out", "/tmp/x"], "--mc must be an integer from 2 to 10000, got 1"),
        (["simulate", "--gait", "crawl"], "--gait must be one of tripod, in_phase, got 'crawl'"),
        (["sweep", "--vary", "voltage=1:2:1", "--out", "/tmp/x"], "unknown variable 'voltage'"),
        (["sweep", "--vary", "frequency=200:100:5", "--out", "/tmp/x"], "STOP >= START"),
        (["sweep", "--vary", "gait=tripod,crawl", "--out", "/tmp/x"], "unknown gait 'crawl'; allowed: tripod"),
        (["sweep", "--vary", "vertical_over_forward=0,10", "--out", "/tmp/x"], "vertical_over_forward must be > 0"),
        (["sweep", "--vary", "surface=wood,ice", "--out", "/tmp/x"], "unknown surface 'ice'; known: metal, wood"),
        (["sweep", "--vary", "frequency=100:1e9:1e-3", "--out", "/tmp/x"], "1e+12 values; a sweep takes at most"),
        (
            ["sweep", "--vary", "frequency=100:200:0.01", "--vary", "amplitude=1:100:0.01", "--out", "/tmp/x"],
            "--vary makes 9.9e+07 conditions",
        ),
        (["sweep", "--vary", "amplitude=10,inf", "--out", "/tmp/x"], "of finite numbers"),
        (  # refused before any run starts, naming where in the sweep
            ["sweep", "--vary", "amplitude=10,2000", "--vary", "frequency=100,120", "--out", "/tmp/x"],
            "--vary: amplitude=2000, frequency=100: |amplitude_v| + |offset_v| must be <= 1000.0 V",
        ),
        (["sweep", "--vary", "cof=0.3,-1", "--out", "/tmp/x"], "--vary: cof=-1: surface 'wood': coefficient_of_fr"),
        (["sensitivity", "--param", "gain=0:1e300", "--out", "/tmp/x"], "gain must be <= 100 (every leg's actuator"),
        (["sensitivity", "--param", "stiffness=0:1", "--out", "/tmp/x"], "stiffness must be > 0"),
        (
            ["sensitivity", "--param", "frequency=100:1e9", "--out", "/tmp/x"],
            "--param frequency up to 1e+09 Hz cannot be resolved",
        ),
        (["simulate", "--effect", "os:path"], "effect 'os:path': path is not a microwalk_ros.studies.effects.Effect"),
        (
            ["simulate", "--effect", "collections:OrderedDict"],
            "OrderedDict is not a microwalk_ros.studies.effects.Effect",
        ),
        (["simulate", "--effect", "tether_drag:bogus=1"], "unknown parameter 'bogus'; allowed: pull_per_weight"),
        (["simulate", "--duration", "1e12"], "GiB of memory is free: shorten the run or lower its sample rate"),
        (["bag", "info", "/nonexistent/bag"], "/nonexistent/bag: no such bag"),
        (["bag", "info", "/"], "/: no .mcap file in the bag directory"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, needle, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_bad_out_fails_before_the_run(tmp_path, capsys):
    """An --out that cannot be written is found before anything is simulated (no run lost),
    and a bag directory that holds something is never written into."""
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "notes.txt").write_text("keep")
    blocker = tmp_path / "file"
    blocker.write_text("")
    cases = [
        (["simulate", "--out", str(taken)], "exists and is not empty"),
        (["simulate", "--out", str(blocker / "bag")], "cannot create the bag directory"),
        (
            ["sweep", "--vary", "frequency=100:110:10", "--out", str(blocker / "sw")],
            "cannot create the sweep directory",
        ),
        (["diagnose", str(REPO / "data" / "paper_measurements" / "proto_80mm"), "--out", str(blocker / "d")], "report"),
    ]
    for args, needle in cases:
        assert main(args) == 2
        out, err = capsys.readouterr()
        assert needle in err and len(err.strip().splitlines()) == 1, err
        assert "forward velocity" not in out and "conditions x" not in out
    assert [f.name for f in taken.iterdir()] == ["notes.txt"]
    conds = tmp_path / "c.csv"
    conds.write_text("frequency_hz,amplitude_v\n110,30\n")
    assert main(["predict", "--model", "proto_80mm", "--conditions", str(conds), "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_warnings_are_one_line_each(tmp_path):
    """A measurement set's unknown column is a one-line warning on stderr, as errors are one line."""
    mset = tmp_path / "set"
    mset.mkdir()
    (mset / "manifest.yaml").write_text("format: microwalk-measurements/1\nrobot: proto_80mm\n")
    (mset / "conditions.csv").write_text("condition,frequency_hz,amplitude_v,velocity_mm_s,lab\na,110,30,3,x\n")
    (tmp_path / "file").write_text("")
    r = run_cli("diagnose", str(mset), "--out", str(tmp_path / "file" / "out"))
    assert r.returncode == 2
    assert r.stderr.splitlines() == [
        f"microwalk: warning: {mset / 'conditions.csv'}: unknown column(s) kept and ignored: lab",
        f"microwalk: error: --out {tmp_path / 'file' / 'out'}: cannot create the report directory (Not a directory)",
    ]


def test_malformed_config_names_the_field(tmp_path, capsys):
    src = Path(__file__).resolve().parents[2] / "config" / "robots" / "proto_80mm.yaml"
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        src.read_text().replace("value: [752.0, 752.0, 678.0, 740.0, 1195.0, 645.0]", "value: [752.0, 752.0]")
    )
    assert main(["simulate", "--robot", str(bad), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "legs.first_mode_stiffness" in err and "6 entries" in err
    bad.write_text(src.read_text().replace("{value: 35.9, unit: mm,", "{value: 35.9, unit: furlong,"))
    assert main(["simulate", "--robot", str(bad), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"microwalk: error: {bad}: legs.lateral: unknown unit 'furlong'; allowed: 1, kg, g")
    bad.write_text("format: microwalk-robot/1\nmass: [1, 2\n")
    assert main(["simulate", "--robot", str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_simulate_prints_speed_and_subprocess_exit_code():
    r = run_cli("simulate", "--robot", "proto_80mm", "--frequency", "130", "--amplitude", "30", "--duration", "1.5")
    assert r.returncode == 0, r.stderr
    speed_line = next(line for line in r.stdout.splitlines() if line.startswith("forward velocity"))
    assert float(speed_line.split()[2]) > 0
    bad = run_cli("simulate", "--duration", "0")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_simulate_runs_at_the_fast_step_and_says_so_unless_dt_is_given(capsys):
    """The default step is the config's fast one for the drive, cut to divide the bag period."""
    assert main(["simulate", "--frequency", "130", "--duration", "1"]) == 0
    out = capsys.readouterr().out.splitlines()[0]
    assert "dt 7.69231e-05 s: the longest converged for this drive; --dt to choose" in out  # 1 ms / 13
    assert main(["simulate", "--frequency", "130", "--duration", "1", "--dt", "2e-5"]) == 0
    out = capsys.readouterr().out.splitlines()[0]
    assert out.endswith("dt 2e-05 s)")


def test_simulate_draws_the_run_with_plot(tmp_path, capsys):
    out = tmp_path / "figs" / "run.svg"
    assert main(["simulate", "--duration", "1", "--plot", str(out)]) == 0
    assert f"plot written to {out}" in capsys.readouterr().out
    assert out.read_text().lstrip().startswith("<?xml") and "gait diagram" in out.read_text()


def test_a_closed_pipe_ends_the_output_quietly():
    """``microwalk simulate | head -1``: exit 0, no error about the pipe."""
    r = subprocess.run(
        f"{sys.executable} -m microwalk_ros.cli.main simulate --duration 1 | head -1; exit ${{PIPESTATUS[0]}}",
        shell=True,
        executable="/bin/bash",
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0 and r.stdout.startswith("robot proto_80mm") and "error" not in r.stderr, r.stderr


def test_sweep_writes_csv_and_plot(tmp_path):
    out = tmp_path / "sweep"
    assert (
        main(
            [
                "sweep",
                "--robot",
                "proto_80mm",
                "--vary",
                "frequency=120:140:20",
                "--vary",
                "amplitude=30,40",
                "--mc",
                "2",
                "--duration",
                "1.0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == 4
    assert {float(r["frequency_hz"]) for r in rows} == {120.0, 140.0}
    assert all(float(r["forward_velocity_mm_s_std"]) >= 0 for r in rows)
    assert {r["gait"] for r in rows} == {"tripod"}  # the drive is recorded with each row
    assert (out / "sweep.png").stat().st_size > 10_000


def test_sweep_over_surfaces_by_name_including_ones_own(tmp_path):
    """Fig. 10 compares wood and metal: surfaces (and gaits) are swept by name, a file's included."""
    lab = tmp_path / "lab.yaml"
    lab.write_text("format: microwalk-surfaces/1\nsurfaces:\n  glass: {cof: 0.05, cor: 0.8, source: x}\n")
    out = tmp_path / "sweep"
    args = ["sweep", "--vary", f"surface=wood,metal,{lab}:glass", "--vary", "amplitude=30", "--mc", "0"]
    assert main([*args, "--duration", "1.0", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [r["surface"] for r in rows] == ["wood", "metal", f"{lab}:glass"]
    speeds = [float(r["forward_velocity_mm_s_mean"]) for r in rows]
    assert len(set(speeds)) == 3  # three grounds, three speeds
    assert (out / "sweep.png").stat().st_size > 10_000


def test_an_interrupted_sweep_keeps_the_conditions_it_finished(tmp_path, monkeypatch, capsys):
    """Ctrl-C in a sweep (here: on its fifth run of 2 variants x 3 frequencies) writes the
    conditions whose every variant had finished and exits 130."""
    from microwalk_ros.studies import sweep

    one, calls = sweep._one, []

    def interrupted_at_the_fifth(job):
        calls.append(job)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return one(job)

    monkeypatch.setattr(sweep, "_one", interrupted_at_the_fifth)
    out = tmp_path / "sweep"
    args = ["sweep", "--vary", "frequency=110,120,130", "--mc", "2", "--workers", "1", "--duration", "0.8"]
    assert main([*args, "--out", str(out)]) == 130
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [float(r["frequency_hz"]) for r in rows] == [110.0, 120.0]
    assert all(float(r["forward_velocity_mm_s_std"]) > 0 for r in rows)  # both variants in each
    assert "interrupted after 2 of 3 conditions" in capsys.readouterr().err
