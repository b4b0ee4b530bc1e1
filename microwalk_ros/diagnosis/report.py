"""Diagnosis outputs: report.json, report.md, plots, and model.yaml (the corrected model)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

MODEL_FORMAT = "microwalk-model/1"


class CorrectedModel(NamedTuple):
    """A corrected model (``model.yaml``): the robot, its effects with their values, and the
    surface of the set it was diagnosed on (older files without one: wood)."""

    robot: str
    effects: list[tuple]
    surface: str


def write(report: dict, out: Path) -> None:
    """The report's files in ``out``, all or none: written apart first, then moved in.

    A write that fails (a full disk) leaves ``out`` as it was and raises OSError naming it.
    """
    out.mkdir(parents=True, exist_ok=True)
    staging = None
    try:
        staging = Path(tempfile.mkdtemp(prefix=".report-", dir=out))
        _write_files(report, staging)
        for f in sorted(staging.iterdir()):
            os.replace(f, out / f.name)
    except OSError as exc:
        raise OSError(f"{out}: cannot write the report ({exc.strerror or exc})") from None
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


def _write_files(report: dict, out: Path) -> None:
    spectra = [t.get("spectra") for t in report.get("traces", [])]
    slim = dict(report, traces=[{k: v for k, v in t.items() if k != "spectra"} for t in report.get("traces", [])])
    (out / "report.json").write_text(json.dumps(slim, indent=2))  # spectra go to spectra.png
    (out / "report.md").write_text(markdown(report))
    verdict = report["verdict"]
    effects = []
    if verdict["effect"] not in ("none", "unexplained"):  # one entry per effect (two for a pair)
        effects = verdict.get("effects") or [
            {"name": verdict.get("spec", verdict["effect"]), "params": verdict["params"]}
        ]
    (out / "model.yaml").write_text(
        yaml.safe_dump(
            {
                "format": MODEL_FORMAT,
                "robot": report["robot"],
                "surface": report["surface"],  # the set's: predict's default for rows naming none
                "effects": effects,
                "source": f"microwalk diagnose {report['set']}: verdict {verdict['effect']}",
            },
            sort_keys=False,
        )
    )
    plots(report, out)
    if any(spectra):
        spectra_plot(report["traces"], spectra, out / "spectra.png")


def spectra_plot(entries: list[dict], spectra: list[dict], path: Path) -> None:
    """One panel per trace and signal: measured, nominal and corrected power spectra."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(entries)
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.6 * n), squeeze=False)
    for ax, entry, sp in zip(axes[:, 0], entries, spectra, strict=True):
        for key, style in (("measured", "k-"), ("nominal", "r--"), ("corrected", "b:")):
            f, p = (np.asarray(a) for a in sp[key])
            ax.semilogy(
                f[1:], np.maximum(p[1:], 1e-30), style, lw=1, label=f"{key} (peak {entry[key]['peak_hz']:.0f} Hz)"
            )
        ax.set_title(f"{entry['condition']}: {entry['signal']}", fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("PSD (m^2/Hz)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def step_range(steps: list[float]) -> str:
    """``[8e-05, 1e-04]`` -> ``80-100 us`` (one step per condition)."""
    low, high = 1e6 * min(steps), 1e6 * max(steps)
    return f"{low:.3g} us" if high - low < 1e-3 else f"{low:.3g}-{high:.3g} us"


def _numerics_line(n: dict | None) -> str:
    if not n:
        return ""
    gap_s, fit_s = n["gap_duration_s"] - n["transient_s"], n["fit_duration_s"] - n["transient_s"]
    line = (
        f"Gap at time steps {step_range(n['gap_time_steps_s'])} averaged over {gap_s:g} s, "
        f"fits at {step_range(n['fit_time_steps_s'])} over {fit_s:g} s "
        f"(numerics correction RMS {n['step_correction_rms_mm_s']:.3f} mm/s)"
    )
    return line + (f"; {n['fallback']}." if n.get("fallback") else ".")


def markdown(report: dict) -> str:
    g, v = report["gap"], report["verdict"]
    lines = [
        f"# Sim-to-real diagnosis of `{report['set']}`",
        "",
        f"Robot `{report['robot']}`, {len(g['per_condition'])} conditions, {report['seconds']:.0f} s.",
        "",
        _numerics_line(report.get("numerics")),
        "",
        f"**Verdict: {v['effect']}** — {v['reason']}.",
        "",
        "## Gap",
        "",
        f"RMSE {g['rmse_mm_s']:.3f} mm/s; chi-square {g['chi2']:.1f} on {len(g['per_condition'])} conditions "
        f"(p = {g['p_value']:.3g})"
        + (
            f"; the best-fitting effect ({g['directed']['effect']}) against the robot's own legs: chi-square "
            f"{g['directed']['chi2_drop']:.1f} lower with {g['directed']['dof']} parameter(s) "
            f"(p = {g['directed']['p_value']:.3g}, Bonferroni over the candidates)"
            if g.get("directed")
            else ""
        )
        + f": {'significant' if g['significant'] else 'not significant'}.",
        "",
        "## Where",
        "",
        "| region | conditions | share of squared gap | mean residual (mm/s) |",
        "| --- | --- | --- | --- |",
    ]
    for w in report["where"][:8]:
        lines.append(
            f"| {w['region']} | {w['conditions']} | {100 * w['share']:.0f} % | {w['mean_residual_mm_s']:+.3f} |"
        )
    if len(report.get("where_quantity", [])) > 1:
        lines += ["", "| measured quantity | conditions | RMS relative gap | share |", "| --- | --- | --- | --- |"]
        for q in report["where_quantity"]:
            gap, share = 100 * q["rms_relative_gap"], 100 * q["share"]
            lines.append(f"| {q['quantity']} | {q['conditions']} | {gap:.0f} % | {share:.0f} % |")
    lines += [
        "",
        "## Candidate effects (held out: " + "; ".join(report["heldout_regions"]) + ")",
        "",
        "Each region is judged on the residual its training conditions do not predict through the "
        "residual covariance (the robot is one leg draw for all its conditions).",
        "",
        "| effect | held-out residual RMS before -> after (mm/s) | shrink | parameters (interval; identifiable) |",
        "| --- | --- | --- | --- |",
    ]
    for e in report["effects"]:
        params = ", ".join(
            f"{k} = {val:.4g} [{e['intervals'][k][0]:.3g}, {e['intervals'][k][1]:.3g}]"
            f"{'' if e['identifiable'][k] else ' (not identifiable)'}"
            for k, val in e["params"].items()
        )
        if e.get("nuisance"):
            params += f"; with robot gain x{e['nuisance']['robot_gain_scale']:.3f}"
        lines.append(
            f"| {e['name']} | {e['heldout_rmse_before_mm_s']:.3f} -> {e['heldout_rmse_after_mm_s']:.3f} | "
            f"{100 * e['heldout_shrink']:.0f} % | {params} |"
        )
    for name, null in report.get("robot_nulls", {}).items():
        lines += [
            "",
            f"{name}, {null.get('meaning', 'a null')}, alone (the robot's own leg draw, not an effect): "
            "held-out shrink "
            f"{100 * null['heldout_shrink']:.0f} % at x{null['params']['scale']:.3f}.",
        ]
    if report.get("traces"):
        lines += [
            "",
            "## Traces (spectra.png)",
            "",
            "| condition | signal | peak meas. / nominal / corrected (Hz) | RMS meas. / nominal / corrected (um) |",
            "| --- | --- | --- | --- |",
        ]
        for t in report["traces"]:
            m, n, c = t["measured"], t["nominal"], t["corrected"]
            lines.append(
                f"| {t['condition']} | {t['signal']} | {m['peak_hz']:.0f} / {n['peak_hz']:.0f} / {c['peak_hz']:.0f} | "
                f"{m['rms_um']:.2f} / {n['rms_um']:.2f} / {c['rms_um']:.2f} |"
            )
        lines.append("")
        for t in report["traces"]:
            top = max(t["bands"], key=lambda b: b["share"])
            g = t["gait_phase"]
            lines.append(
                f"- {t['condition']} {t['signal']}: {100 * top['share']:.0f} % of the spectral gap {top['band']}; "
                f"{100 * g['contact']:.0f} % of the waveform gap in contact, {100 * g['flight']:.0f} % in flight"
            )
    if report.get("observables"):
        lines += ["", "## Other measured quantities", "", "| condition | quantity | measured | nominal | corrected |"]
        lines.append("| --- | --- | --- | --- | --- |")
        for o in report["observables"]:
            for key in ("foot_z_amplitude_um", "body_z_peak_hz"):
                if key in o:
                    v = o[key]
                    values = " | ".join(f"{v[k]:.4g}" for k in ("measured", "nominal", "corrected"))
                    lines.append(f"| {o['condition']} | {key} | {values} |")
    return "\n".join(lines) + "\n"


def plots(report: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    from ..studies.experiment import label

    rows = report["gap"]["per_condition"]
    varied = [v for v in ("frequency_hz", "amplitude_v") if len({r[v] for r in rows}) > 1] or ["frequency_hz"]
    fig, axes = plt.subplots(1, len(varied), figsize=(5.5 * len(varied), 4.2), squeeze=False)
    for ax, var in zip(axes[0], varied, strict=True):
        x = np.array([r[var] for r in rows])
        shift = 0.005 * (x.max() - x.min() or 1.0)  # side by side, not on top of each other
        for key, dx, fmt, name in (
            ("measured", 0.0, "ko", "measured (+-1 SD over trials)"),
            ("simulated", shift, "r^", "nominal model (+-1 SD over leg variants)"),
        ):
            y = [r[f"{key}_mm_s"] for r in rows]
            err = [r[f"{key}_std_mm_s"] for r in rows]
            ax.errorbar(x + dx, y, yerr=err, fmt=fmt, ms=4, capsize=2, label=name)
        if rows and rows[0].get("corrected_mm_s") is not None:
            ax.plot(x - shift, [r["corrected_mm_s"] for r in rows], "bs", ms=4, label="corrected model")
        ax.set_xlabel(label(var))
        ax.set_ylabel("forward velocity (mm/s)")
        ax.legend(fontsize=8)
    fig.suptitle(f"verdict: {report['verdict']['effect']}")
    fig.tight_layout()
    fig.savefig(out / "speed.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    residual = [r["residual_mm_s"] for r in rows]
    bound = max([abs(v) for v in residual] + [1e-9])
    sc = ax.scatter(
        [r["frequency_hz"] for r in rows],
        [r["amplitude_v"] for r in rows],
        c=residual,
        cmap="coolwarm",
        norm=TwoSlopeNorm(vcenter=0.0, vmin=-bound, vmax=bound),  # white is no gap
        s=80,
    )
    fig.colorbar(sc, label="measured - simulated (mm/s)")
    ax.set_xlabel(label("frequency_hz"))
    ax.set_ylabel(label("amplitude_v"))
    ax.set_title("residual map")
    fig.tight_layout()
    fig.savefig(out / "residuals.png", dpi=110)
    plt.close(fig)


def load_model(path: Path) -> CorrectedModel:
    """Read a model.yaml; ValueError names what is wrong."""
    from ..studies.effects import resolve

    data = yaml.safe_load(Path(path).read_text())
    if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: format must be {MODEL_FORMAT!r}")
    if not isinstance(data.get("robot"), str) or not data["robot"]:
        raise ValueError(f"{path}: robot: a config name or a robot YAML path is required")
    effects = []
    for i, e in enumerate(data.get("effects") or []):
        try:
            eff = resolve(e["name"])
        except (KeyError, TypeError):
            raise ValueError(f"{path}: effects[{i}]: needs a name") from None
        effects.append((eff, eff.check(e.get("params") or {})))
    return CorrectedModel(data["robot"], effects, str(data.get("surface") or "wood"))
