"""Plots name quantities with units, explain their error bars and centre the residual map on zero."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from microwalk_ros.diagnosis import report  # noqa: E402
from microwalk_ros.studies import sweep  # noqa: E402
from microwalk_ros.studies.experiment import Condition, label, short_label  # noqa: E402


@pytest.fixture
def captured(monkeypatch):
    """The figures a plotting function made, kept open for the test to read."""
    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    return figures


def test_labels_carry_quantities_and_units():
    assert label("frequency_hz") == "drive frequency (Hz)" and label("amplitude_v") == "drive amplitude (V)"
    assert short_label("amplitude_v", 20.0) == "20 V" and short_label("cof", 0.3) == "coefficient of friction 0.3"


def test_the_sweep_plot_names_its_axes_and_error_bars(tmp_path, captured):
    stats = {"forward_velocity_mm_s": (1.0, 0.1)}
    rows = [sweep.SweepRow(Condition(f, a), stats) for f in (110.0, 120.0) for a in (20.0, 30.0)]
    sweep.plot(rows, ["frequency", "amplitude"], tmp_path / "s.png", "t")
    ax = captured[0].axes[0]
    assert ax.get_xlabel() == "drive frequency (Hz)" and "(mm/s)" in ax.get_ylabel()
    legend = ax.get_legend()
    assert "SD over leg variants" in legend.get_title().get_text()
    assert [t.get_text() for t in legend.get_texts()] == ["20 V", "30 V"]


def _report(amplitudes):
    rows = [
        {
            "frequency_hz": f,
            "amplitude_v": a,
            "measured_mm_s": 1.0,
            "measured_std_mm_s": 0.1,
            "simulated_mm_s": 1.0 + r,
            "simulated_std_mm_s": 0.1,
            "residual_mm_s": -r,
        }
        for (f, a), r in zip(
            [(f, a) for f in (100.0, 120.0, 140.0) for a in amplitudes], [0.1, 0.2, 3.0, -0.5, 0.4, 0.0], strict=False
        )
    ]
    return {"gap": {"per_condition": rows}, "verdict": {"effect": "none"}}


def test_the_residual_map_is_centred_on_zero(tmp_path, captured):
    report.plots(_report((20.0, 30.0)), tmp_path)
    maps = [f for f in captured if any(ax.get_title() == "residual map" for ax in f.axes)]
    sc = maps[0].axes[0].collections[0]
    assert sc.norm.vcenter == 0.0 and sc.norm.vmin == -sc.norm.vmax


def test_a_one_amplitude_set_has_no_amplitude_panel(tmp_path, captured):
    report.plots(_report((30.0,)), tmp_path)
    speed = captured[0]
    assert [ax.get_xlabel() for ax in speed.axes] == ["drive frequency (Hz)"]


def test_the_run_plot_draws_feet_gait_body_and_foot_paths(tmp_path, captured):
    from microwalk_ros.io.config import load_robot
    from microwalk_ros.studies.conditions import simulate
    from microwalk_ros.studies.experiment import Numerics
    from microwalk_ros.studies.run_plot import plot_run

    cfg = load_robot("proto_80mm")
    _, traj = simulate(cfg, Condition(130, 30), Numerics(duration_s=0.3, transient_s=0.1), sample_rate_hz=13000)
    plot_run(traj, 130.0, tmp_path / "run.png", "title")
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = captured[0]
    z, gait, body, path, pitch = fig.axes
    assert z.get_ylabel() == "foot z relative to the body (um)" and len(z.get_lines()) == 6
    assert [t.get_text() for t in gait.get_yticklabels()] == [f"leg {j}" for j in range(1, 7)]
    assert len(gait.collections) == 6  # one bar set per foot
    assert body.get_ylabel().endswith("(um)") and pitch.get_ylabel() == "body pitch (mrad)"
    assert path.get_xlabel() == "foot y relative to the body (um)" and len(path.get_lines()) == 6
    span = z.get_lines()[0].get_xdata()
    assert span[-1] == pytest.approx(5 / 130 * 1e3, rel=0.05)  # the last five periods, in ms
