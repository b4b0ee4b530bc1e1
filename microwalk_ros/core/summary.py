"""Summaries of a run, measured the way the paper measured its prototypes."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from . import kernel
from .simulation import Trajectory

VIDEO_FRAME_RATE_HZ = 30.0  # the paper tracked the robot in video frames


@dataclass(frozen=True)
class Summary:
    """Scalar results of a run (SI, except where the name says mm or um)."""

    forward_velocity_mm_s: float
    vertical_velocity_mm_s: float
    heading_change_rad: float
    path_length_mm: float
    foot_z_amplitude_um: list[float]
    foot_y_amplitude_um: list[float]
    step_height_um: list[float]
    contact_duty: list[float]
    impacts_per_cycle: list[float]  # footfalls (first impact of a bounce sequence) per drive cycle
    airborne_fraction: float
    body_z_first_peak_hz: float
    body_z_dominant_hz: float
    max_penetration_um: float

    def as_dict(self) -> dict:
        return asdict(self)


def forward_velocity(t: np.ndarray, odometry_m: np.ndarray, frame_rate_hz: float = VIDEO_FRAME_RATE_HZ) -> float:
    """Mean of the frame-to-frame numerical derivative of the walked distance (paper's method)."""
    if len(t) < 2:
        return 0.0
    frames = np.arange(t[0], t[-1], 1.0 / frame_rate_hz)
    if len(frames) < 2:
        return float((odometry_m[-1] - odometry_m[0]) / (t[-1] - t[0]))
    s = np.interp(frames, t, odometry_m)
    return float(np.mean(np.diff(s) / np.diff(frames)))


def spectrum_peaks(
    t: np.ndarray, signal: np.ndarray, min_hz: float = 5.0, rel_height: float = 0.2
) -> tuple[float, float]:
    """First (lowest) significant peak and the dominant peak of a signal's amplitude spectrum."""
    if len(t) < 16:
        return float("nan"), float("nan")
    dt = float(np.mean(np.diff(t)))
    y = signal - np.polyval(np.polyfit(t, signal, 1), t)
    amp = np.abs(np.fft.rfft(y * np.hanning(len(y))))
    f = np.fft.rfftfreq(len(y), dt)
    keep = f >= min_hz
    f, amp = f[keep], amp[keep]
    if len(amp) < 3 or amp.max() <= 0:
        return float("nan"), float("nan")
    dominant = float(f[np.argmax(amp)])
    local = (amp[1:-1] > amp[:-2]) & (amp[1:-1] >= amp[2:]) & (amp[1:-1] >= rel_height * amp.max())
    idx = np.flatnonzero(local) + 1
    first = float(f[idx[0]]) if len(idx) else dominant
    return first, dominant


FOOTFALL_GAP_PERIODS = 0.25  # a bounce sequence ends after a quarter drive period without an impact


def footfall_gap_s(drive_frequency_hz: float) -> float:
    """The time without an impact after which a foot's next impact starts a new stance.

    A quarter of the drive period (of 1 Hz for a drive slower than that, or none).
    """
    return FOOTFALL_GAP_PERIODS / max(drive_frequency_hz, 1.0)


def footfalls(events: np.ndarray, min_gap_s: float) -> np.ndarray:
    """Mask of the impacts that start a stance: the first of each bounce sequence.

    A foot landing with restitution bounces in a geometric sequence of ever smaller hops;
    an impact counts as a new footfall only after ``min_gap_s`` without one on that foot.
    """
    mask = np.zeros(len(events), dtype=bool)
    last: dict[int, float] = {}
    for i, (t, leg) in enumerate(events[:, :2]):
        j = int(leg)
        mask[i] = t - last.get(j, -np.inf) > min_gap_s
        last[j] = t
    return mask


def summarize(traj: Trajectory, drive_frequency_hz: float, transient_s: float = 0.5) -> Summary:
    """Summarise a trajectory, discarding the first ``transient_s`` seconds."""
    keep = traj.t >= traj.t[0] + min(transient_s, 0.5 * (traj.t[-1] - traj.t[0]))
    t = traj.t[keep]
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    feet = traj.feet[keep]
    contact = traj.contact[keep]
    half_pp = lambda a: 0.5 * (a.max(axis=0) - a.min(axis=0))  # noqa: E731
    events = traj.events[traj.events[:, 0] >= t[0]] if len(traj.events) else traj.events
    cycles = max(duration * drive_frequency_hz, 1e-9)
    n_legs = traj.feet.shape[1]
    starts = events[footfalls(events, footfall_gap_s(drive_frequency_hz))] if len(events) else events
    impacts = [float(np.sum(starts[:, 1] == j)) / cycles if len(starts) else 0.0 for j in range(n_legs)]
    first, dominant = spectrum_peaks(t, traj.body_pose[keep, 1])
    return Summary(
        forward_velocity_mm_s=1e3 * forward_velocity(t, traj.path[keep, kernel.P_ODOM]),
        vertical_velocity_mm_s=1e3 * float(np.mean(traj.body_twist[keep, 1])),
        heading_change_rad=float(traj.path[keep, kernel.P_HEADING][-1] - traj.path[keep, kernel.P_HEADING][0]),
        path_length_mm=1e3 * float(np.sum(np.hypot(np.diff(traj.path[keep, 0]), np.diff(traj.path[keep, 1])))),
        foot_z_amplitude_um=(1e6 * half_pp(feet[:, :, kernel.F_Z_REL])).tolist(),
        foot_y_amplitude_um=(1e6 * half_pp(feet[:, :, kernel.F_Y_REL])).tolist(),
        step_height_um=(1e6 * feet[:, :, kernel.F_HEIGHT].max(axis=0)).tolist(),
        contact_duty=contact.mean(axis=0).tolist(),
        impacts_per_cycle=impacts,
        airborne_fraction=float(np.mean(~contact.any(axis=1))),
        body_z_first_peak_hz=first,
        body_z_dominant_hz=dominant,
        max_penetration_um=float(max(0.0, -1e6 * traj.feet[:, :, kernel.F_HEIGHT].min())),
    )
