"""One run's time series, drawn: what the feet and the body did over the last drive cycles.

Four panels over the same window (the last few periods of the run): each foot's height
relative to the body, the gait diagram (which feet touch the ground when), the body's
vertical motion and pitch, and each free foot's path in the leg's forward-vertical plane
(a line for legs that bend in one axis; a loop, the paper's pseudo-ellipse, for legs that
bend in two).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import kernel
from ..core.simulation import Trajectory

PERIODS = 5  # drive periods shown


def window(traj: Trajectory, frequency_hz: float, periods: int = PERIODS) -> np.ndarray:
    """The samples of the last ``periods`` drive periods (all of them if the run is shorter)."""
    if len(traj.t) == 0:
        raise ValueError("the run recorded no samples: give it a sample rate")
    return traj.t >= traj.t[-1] - periods / frequency_hz


def plot_run(traj: Trajectory, frequency_hz: float, path: Path, title: str, periods: int = PERIODS) -> None:
    """Save the four panels of ``traj`` (sampled at least 20 times a period) to ``path`` (png, pdf, svg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keep = window(traj, frequency_hz, periods)
    t_ms = 1e3 * (traj.t[keep] - traj.t[keep][0])
    feet = traj.feet[keep]
    n_legs = feet.shape[1]
    colours = plt.get_cmap("tab10")(np.arange(n_legs) % 10)
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 7.0))
    (ax_z, ax_gait), (ax_body, ax_path) = axes

    for j in range(n_legs):
        ax_z.plot(t_ms, 1e6 * feet[:, j, kernel.F_Z_REL], color=colours[j], lw=1, label=f"leg {j + 1}")
    ax_z.set_xlabel("time (ms)")
    ax_z.set_ylabel("foot z relative to the body (um)")
    ax_z.set_title("foot heights")
    ax_z.legend(fontsize=7, ncol=2)

    contact = traj.contact[keep].astype(bool)
    dt_ms = float(np.median(np.diff(t_ms))) if len(t_ms) > 1 else 0.0
    for j in range(n_legs):
        on = np.flatnonzero(np.diff(np.concatenate([[0], contact[:, j].astype(int), [0]])))
        spans = [(t_ms[a], (t_ms[b - 1] - t_ms[a]) + dt_ms) for a, b in zip(on[::2], on[1::2], strict=True)]
        ax_gait.broken_barh(spans, (j + 0.6, 0.8), color=colours[j])
    ax_gait.set_yticks(np.arange(1, n_legs + 1), [f"leg {j + 1}" for j in range(n_legs)])
    ax_gait.set_ylim(0.4, n_legs + 0.6)
    ax_gait.invert_yaxis()
    ax_gait.set_xlim(t_ms[0], t_ms[-1] + dt_ms)
    ax_gait.set_xlabel("time (ms)")
    ax_gait.set_title("gait diagram (bars: foot on the ground)")

    pose = traj.body_pose[keep]
    ax_body.plot(t_ms, 1e6 * pose[:, 1], color="k", lw=1)
    ax_body.set_xlabel("time (ms)")
    ax_body.set_ylabel("body z from its standing pose (um)")
    ax_body.set_title("body")
    pitch = ax_body.twinx()
    pitch.plot(t_ms, 1e3 * pose[:, 2], color="tab:red", lw=1)
    pitch.set_ylabel("body pitch (mrad)", color="tab:red")

    last = traj.t[keep] >= traj.t[-1] - 1.0 / frequency_hz  # one period: the closed path
    for j in range(n_legs):
        ax_path.plot(1e6 * feet[last, j, kernel.F_Y_REL], 1e6 * feet[last, j, kernel.F_Z_REL], color=colours[j], lw=1)
    ax_path.set_xlabel("foot y relative to the body (um)")
    ax_path.set_ylabel("foot z relative to the body (um)")
    ax_path.set_title("foot paths over the last period")

    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
