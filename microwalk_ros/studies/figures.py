"""The paper's simulation figures regenerated, each with what the paper states drawn on it, and a page.

Figs. 7-8 (the 30 mm robot's body bounce and its spectrum), 9 (speed over frequency), 10
(voltage, one and two modes), 11 (payload, four and six feet), 12 (the free z/y ratio)
and 13 (friction and restitution), with Monte Carlo error bars as the paper draws them
(the nominal robot and ``mc`` leg variants: mean and standard deviation), plus each
leg's free foot path (the pseudo-ellipses). ``index.html`` shows them with the table of
every check of :mod:`.facts`: the paper's claim, the model's value, trained or
predicted, holds or not.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core import kernel
from ..core.actuation import tripod
from ..core.robot import RunParams
from ..core.simulation import Simulation
from ..io.config import RobotConfig, load_robot, surface
from .conditions import batch_speeds, simulate, variants
from .experiment import Condition, Numerics
from .facts import Outcome, evaluate, fig11_robots, paper_results


@dataclass(frozen=True)
class Figure:
    """One image written, and what it shows."""

    file: str
    title: str
    caption: str


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _ensemble(cfg: RobotConfig, conds: list[Condition], num: Numerics, robots) -> tuple[np.ndarray, np.ndarray]:
    s = batch_speeds(cfg, conds, num, robots)
    return s.mean(axis=1), s.std(axis=1)


def _errorbars(ax, x, mean, sd, label: str) -> None:
    """The model's curve: the robots' mean with their standard deviation, as the paper's error bars."""
    ax.errorbar(x, mean, sd, fmt="o-", ms=3, capsize=2, label=label)


def _save(fig, out: Path, name: str) -> str:
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    _pyplot().close(fig)
    return name


def _frequency(cfg, robots, num, out) -> Figure:
    plt = _pyplot()
    freqs = np.arange(100, 201, 5.0)
    mean, sd = _ensemble(cfg, [Condition(f, 30) for f in freqs], num, robots)
    lo, hi = paper_results()["speed_80mm_wood_near_resonance"]["measured_range_mm_s"]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.fill_between([110, 140], lo, hi, color="0.85", label=f"paper: measured {lo}-{hi} mm/s")
    ax.axvline(paper_results()["chassis_mode_80mm"]["frequency_hz"], color="0.6", ls=":", label="paper: chassis mode")
    _errorbars(ax, freqs, mean, sd, f"model, {len(robots)} robots")
    ax.set(xlabel="drive frequency (Hz)", ylabel="speed (mm/s)", title="Fig. 9: 80 mm robot, wood, 30 V")
    ax.legend(fontsize=7)
    return Figure(_save(fig, out, "fig09_frequency.png"), "Fig. 9: speed over frequency", "wood, 30 V square waves")


def _voltage(cfg, robots, num, out) -> Figure:
    plt = _pyplot()
    volts = np.arange(15, 46, 5.0)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for modes in (2, 1):
        mean, sd = _ensemble(
            cfg, [Condition(140, v, surface="metal") for v in volts], replace(num, n_modes=modes), robots
        )
        _errorbars(ax, volts, mean, sd, f"model, {modes} mode{'s' * (modes > 1)}")
    ax.set(xlabel="amplitude (V)", ylabel="speed (mm/s)", title="Fig. 10: 80 mm robot, metal, 140 Hz")
    ax.text(0.02, 0.04, "paper: a local maximum in voltage", transform=ax.transAxes, fontsize=7)
    ax.legend(fontsize=7)
    return Figure(_save(fig, out, "fig10_voltage.png"), "Fig. 10: speed over voltage", "one and two modes per leg")


def _payload(cfg, robots, num, out) -> Figure:
    plt = _pyplot()
    ratios = np.linspace(1.0, 2.0, 6)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for label, c in (*fig11_robots(cfg).items(), ("the config's robot (raised feet come down under load)", cfg)):
        rs = [c.params] + [replace(r, foot_clearance_m=c.params.foot_clearance_m) for r in robots[1:]]
        mean, sd = _ensemble(c, [Condition(130, 30, payload_ratio=r) for r in ratios], num, rs)
        _errorbars(ax, ratios, mean, sd, f"model, {label}")
    ax.set(xlabel="mass ratio (total / robot)", ylabel="speed (mm/s)", title="Fig. 11: 80 mm robot, 130 Hz, 30 V")
    ax.text(0.02, 0.04, "paper: carries more than its own mass, slower", transform=ax.transAxes, fontsize=7)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)  # below: the curves cross
    return Figure(
        _save(fig, out, "fig11_payload.png"), "Fig. 11: payload", "four and six loaded feet, and the config's robot"
    )


def _ratio(cfg, robots, num, out) -> Figure:
    plt = _pyplot()
    ratios = np.array([3.0, 5.0, 7.5, 10.0, 15.0, 20.0, 30.0])
    mean, sd = _ensemble(
        cfg, [Condition(140, 30, surface="metal", vertical_over_forward=r) for r in ratios], num, robots
    )
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.axvline(paper_results()["yz_motion_ratio_80mm"]["z_over_y"], color="0.6", ls=":", label="paper: measured 10")
    _errorbars(ax, ratios, mean, sd, f"model, {len(robots)} robots")
    ax.set(xscale="log", xlabel="free foot z / y", ylabel="speed (mm/s)", title="Fig. 12: 80 mm robot, metal, 140 Hz")
    ax.legend(fontsize=7)
    return Figure(_save(fig, out, "fig12_ratio.png"), "Fig. 12: vertical over axial motion", "30 V")


def _contact(cfg, robots, num, out) -> Figure:
    plt = _pyplot()
    lo, hi = paper_results()["speed_range_80mm_120hz"]["approx_range_mm_s"]
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4), sharey=True)
    for ax, key, values in (
        (axes[0], "cof", np.array([0.02, 0.05, 0.1, 0.2, 0.3, 0.6, 1.0])),
        (axes[1], "cor", np.array([0.1, 0.3, 0.5, 0.7, 0.9])),
    ):
        mean, sd = _ensemble(cfg, [Condition(120, 30, **{key: v}) for v in values], num, robots)
        ax.axhspan(lo, hi, color="0.88", label=f"paper: experimental range {lo}-{hi}")
        _errorbars(ax, values, mean, sd, "model")
        ax.set(xlabel=key.upper(), title=f"Fig. 13: {key.upper()}, 120 Hz, 30 V")
    axes[0].set_ylabel("speed (mm/s)")
    axes[0].legend(fontsize=7)
    return Figure(_save(fig, out, "fig13_contact.png"), "Fig. 13: friction and restitution", "80 mm robot, wood")


def _bounce(cfg30: RobotConfig, duration_s: float, out) -> Figure:
    plt = _pyplot()
    _, tr = simulate(cfg30, Condition(1400, 15), Numerics(duration_s=duration_s), sample_rate_hz=20_000)
    keep = tr.t > 0.5
    t, z = tr.t[keep], tr.body_pose[keep, 1] * 1e6
    spectrum = np.abs(np.fft.rfft(z - z.mean()))
    freq = np.fft.rfftfreq(len(z), t[1] - t[0])
    lo, hi = paper_results()["body_bounce_30mm"]["first_fft_peak_hz_range"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    last = t > t[-1] - 0.1
    a.plot(1e3 * (t[last] - t[last][0]), z[last], lw=0.8)
    a.set(xlabel="time (ms)", ylabel="body z (um)", title="Fig. 7: 30 mm robot, 1400 Hz, 15 V")
    b.axvspan(lo, hi, color="0.85", label=f"paper: first peak {lo}-{hi} Hz")
    b.semilogx(freq[1:], spectrum[1:], lw=0.8, label="model")
    b.set(xlabel="frequency (Hz)", ylabel="|FFT| body z", title="Fig. 8: its spectrum")
    b.legend(fontsize=7)
    return Figure(_save(fig, out, "fig07_08_body_bounce_30mm.png"), "Figs. 7-8: body bounce", "30 mm robot")


def _foot_paths(cfg, out) -> Figure:
    plt = _pyplot()
    f = cfg.nominal_frequency_hz
    sim = Simulation(cfg.params, RunParams(surface("wood"), dofs="held", ground=False), tripod(30, f))
    sim.run(0.3)
    tr = sim.run(1.0 / f, sample_rate_hz=400 * f)
    fig, ax = plt.subplots(figsize=(5, 4))
    for j in range(cfg.params.n_legs):
        ax.plot(1e6 * tr.feet[:, j, kernel.F_Y_REL], 1e6 * tr.feet[:, j, kernel.F_Z_REL], label=f"leg {j + 1}")
    ax.set(xlabel="foot y (um)", ylabel="foot z (um)", title=f"free foot paths, 80 mm robot held, {f:g} Hz, 30 V")
    ax.legend(fontsize=7)
    return Figure(_save(fig, out, "foot_paths.png"), "Free foot paths", "one drive period of each held leg")


def make_figures(
    out: Path, mc: int = 9, seed: int = 0, duration_s: float = 3.0, checks: bool = True
) -> tuple[list[Figure], list[Outcome]]:
    """Write every figure and ``index.html`` into ``out``; the figures and the checks' outcomes."""
    out.mkdir(parents=True, exist_ok=True)
    cfg, cfg30 = load_robot("proto_80mm"), load_robot("proto_30mm")
    robots = [cfg.params] + variants(cfg, mc, seed)
    num = Numerics(duration_s=duration_s)
    figures = [
        _bounce(cfg30, max(duration_s, 1.5), out),
        _frequency(cfg, robots, num, out),
        _voltage(cfg, robots, num, out),
        _payload(cfg, robots, num, out),
        _ratio(cfg, robots, num, out),
        _contact(cfg, robots, num, out),
        _foot_paths(cfg, out),
    ]
    outcomes = evaluate() if checks else []
    (out / "index.html").write_text(page(figures, outcomes, mc))
    return figures, outcomes


def page(figures: list[Figure], outcomes: list[Outcome], mc: int) -> str:
    """The HTML page: every figure, then the table of checks. It marks on ``<body>`` whether each image loaded."""
    rows = "".join(
        "<tr class='{cls}'><td>{name}</td><td>{robot}</td><td>{claim}</td><td>{model}</td><td>{role}</td>"
        "<td>{verdict}</td></tr>".format(
            cls="holds" if o.holds else "misses",
            name=html.escape(o.check.name),
            robot=html.escape(o.check.robot),
            claim=html.escape(o.check.claim),
            model=html.escape(" ".join(np.array2string(np.asarray(o.value, dtype=float), precision=3).split())),
            role=o.role,
            verdict="holds" if o.holds else "misses",
        )
        for o in outcomes
    )
    cards = "".join(
        f"<figure><img src='{html.escape(f.file)}' alt='{html.escape(f.title)}'>"
        f"<figcaption>{html.escape(f.title)}: {html.escape(f.caption)}</figcaption></figure>"
        for f in figures
    )
    held = [o for o in outcomes if o.role == "predicted"]
    summary = (
        f"<p>{sum(o.holds for o in held)} of {len(held)} predicted checks hold; "
        f"{sum(o.holds for o in outcomes if o.role == 'trained')} of {len(outcomes) - len(held)} trained ones.</p>"
        if outcomes
        else ""
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>microwalk_ros: the paper's figures</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }} figure {{ display: inline-block; margin: 0.5em; }}
img {{ max-width: 640px; }} table {{ border-collapse: collapse; font-size: 0.85em; }}
td, th {{ border: 1px solid #bbb; padding: 0.2em 0.4em; vertical-align: top; }}
tr.misses td:last-child {{ color: #a00; }} tr.holds td:last-child {{ color: #060; }}
</style></head>
<body data-images="pending">
<h1>The paper's figures, simulated</h1>
<p>Error bars: the nominal robot and {mc} Monte Carlo leg variants (mean and standard deviation).
Grey bands and lines: what the paper states (data/paper_facts.yaml).</p>
{cards}
<h2>The paper's checks</h2>
{summary}
<table><tr><th>check</th><th>robot</th><th>paper</th><th>model</th><th>role</th><th>verdict</th></tr>{rows}</table>
<script>
window.addEventListener("load", function () {{
  var imgs = Array.prototype.slice.call(document.images);
  var broken = imgs.filter(function (i) {{ return !(i.complete && i.naturalWidth > 0); }});
  document.body.setAttribute("data-images", broken.length ? "broken " + broken.map(function (i) {{
    return i.getAttribute("src"); }}).join(",") : "loaded " + imgs.length);
}});
</script>
</body></html>
"""
