"""Measured time series against the model: spectra of foot and body vertical motion.

A condition's ``trace`` is a rosbag2 MCAP bag on the simulator's topics (a laser
vibrometer on a foot or on the body, written in our topic layout, or a bag recorded from
the simulator itself). Two signals are read when present:

* ``foot_z``: every foot's vertical displacement relative to the body, from
  ``/microwalk/feet/state`` (sensor_msgs/JointState, positions ``2 j + 1``), averaged
  over the feet into one spectrum;
* ``body_z``: the body's height, from ``/microwalk/odom`` (nav_msgs/Odometry).

For each, the measured power spectrum (Welch) is set against the nominal model's and the
corrected model's at the same condition, sample rate and duration; the report gives the
peak frequency and the RMS amplitude of each, so a resonance the model lacks (the
paper's chassis mode) shows as a peak the nominal spectrum has not. The gap is located
in frequency (share of the spectral difference below the drive, at it, at its low
harmonics, above) and in the gait (share of the drive-phase-averaged waveform difference
falling in the model's contact and flight phases). Messages are
decoded with ``rosbags`` (pure Python), so diagnosis needs no ROS installation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import welch

from ..core import kernel
from ..io.bag import BagError, read_messages
from ..studies.conditions import simulate
from ..studies.experiment import Numerics

FEET_TOPIC = "/microwalk/feet/state"
ODOM_TOPIC = "/microwalk/odom"
MIN_SAMPLES = 64  # fewer samples than this give no usable spectrum


@dataclass
class Signal:
    """One measured or simulated signal: sample times (s) and values (m), one column per foot."""

    t: np.ndarray
    values: np.ndarray  # (samples, channels)

    @property
    def sample_rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t)))


def read_trace(path: Path) -> dict[str, Signal]:
    """The ``foot_z`` and ``body_z`` signals of a trace bag; ``BagError`` names what is wrong."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {FEET_TOPIC: "sensor_msgs/msg/JointState", ODOM_TOPIC: "nav_msgs/msg/Odometry"}
    samples: dict[str, list] = {FEET_TOPIC: [], ODOM_TOPIC: []}
    for topic, _, _, data in read_messages(path):
        if topic not in types:
            continue
        msg = store.deserialize_cdr(data, types[topic])
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if topic == FEET_TOPIC:
            n_feet = len(msg.position) // 3  # y, z per foot, then the contact flags
            samples[topic].append((t, np.asarray(msg.position[1 : 2 * n_feet : 2], float)))
        else:
            samples[topic].append((t, np.array([msg.pose.pose.position.z])))
    out = {}
    for topic, name in ((FEET_TOPIC, "foot_z"), (ODOM_TOPIC, "body_z")):
        rows = samples[topic]
        if len(rows) >= MIN_SAMPLES:
            rows.sort(key=lambda r: r[0])
            out[name] = Signal(np.array([r[0] for r in rows]), np.vstack([r[1] for r in rows]))
    if not out:
        raise BagError(f"{path}: no trace in it: needs >= {MIN_SAMPLES} messages on {FEET_TOPIC} or {ODOM_TOPIC}")
    return out


def spectrum(sig: Signal) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and power spectral density (m^2/Hz) averaged over the channels."""
    y = sig.values - sig.values.mean(axis=0)
    nper = min(len(y), 2048)
    f, p = welch(y, fs=sig.sample_rate_hz, nperseg=nper, axis=0)
    return f, p.mean(axis=1)


def features(sig: Signal) -> dict:
    f, p = spectrum(sig)
    band = f > 2.0  # above the slow drift of a walking body
    peak = float(f[band][np.argmax(p[band])]) if band.any() else 0.0
    rms = float(np.sqrt(np.mean((sig.values - sig.values.mean(axis=0)) ** 2)))
    return {"peak_hz": peak, "rms_um": 1e6 * rms}


def _simulated(cfg, cond, sig: Signal, effects) -> tuple[dict[str, Signal], Signal]:
    """The model's signals at the trace's rate and duration, and its feet's contact flags."""
    duration = float(sig.t[-1] - sig.t[0])
    num = Numerics(duration_s=duration + 0.5, transient_s=0.5)
    _, traj = simulate(cfg, cond, num, sample_rate_hz=sig.sample_rate_hz, effects=effects)
    keep = traj.t >= traj.t[-1] - duration
    signals = {
        "foot_z": Signal(traj.t[keep], traj.feet[keep][:, :, kernel.F_Z_REL]),
        "body_z": Signal(traj.t[keep], traj.body_pose[keep][:, 1:2]),
    }
    return signals, Signal(traj.t[keep], traj.contact[keep].astype(float))


def bands(frequency_hz: float) -> list[tuple[str, float, float]]:
    """Spectral bands relative to the drive: below it, at it, its low harmonics, above."""
    f = frequency_hz
    return [
        (f"below drive (< {0.5 * f:g} Hz)", 0.0, 0.5 * f),
        (f"drive ({0.5 * f:g}-{1.5 * f:g} Hz)", 0.5 * f, 1.5 * f),
        (f"harmonics 2-3 ({1.5 * f:g}-{3.5 * f:g} Hz)", 1.5 * f, 3.5 * f),
        (f"above (> {3.5 * f:g} Hz)", 3.5 * f, np.inf),
    ]


def band_shares(spec_measured, spec_model, frequency_hz: float) -> list[dict]:
    """Where in the spectrum the measured and model spectra differ: share of |dPSD| per band."""
    f, pm = spec_measured
    fs, ps = spec_model
    gap = np.abs(pm - np.interp(f, fs, ps))
    total = float(np.sum(gap)) or 1.0
    return [
        {"band": label, "share": float(np.sum(gap[(f >= lo) & (f < hi)]) / total)}
        for label, lo, hi in bands(frequency_hz)
    ]


def phase_shares(measured: Signal, model: Signal, contact: Signal, frequency_hz: float, n_bins: int = 40) -> dict:
    """Which phase of the gait the gap sits in: the squared difference of the drive-phase
    averaged waveforms, split by the model's contact fraction at each phase.

    Phase is the drive phase of the trace's time stamps (simulated time runs on the drive's
    clock, as a measurement synchronised to the drive does).
    """

    def folded(sig: Signal) -> np.ndarray:
        phase = np.mod(sig.t * frequency_hz, 1.0)
        idx = np.minimum((phase * n_bins).astype(int), n_bins - 1)
        y = sig.values.mean(axis=1) - sig.values.mean()
        sums = np.bincount(idx, weights=y, minlength=n_bins)
        counts = np.maximum(np.bincount(idx, minlength=n_bins), 1)
        return sums / counts

    gap2 = (folded(measured) - folded(model)) ** 2
    in_contact = np.clip(folded(Signal(contact.t, contact.values)) + contact.values.mean(), 0.0, 1.0)
    total = float(np.sum(gap2)) or 1.0
    share = float(np.sum(gap2 * in_contact) / total)
    return {"contact": share, "flight": 1.0 - share}


def load_all(rows) -> dict[str, dict[str, Signal]]:
    """Every row's trace, read before any fitting so a bad bag fails at once (``BagError``)."""
    return {row.id: read_trace(row.trace) for row in rows if row.trace is not None}


def compare(cfg, rows, effects, measured: dict[str, dict[str, Signal]]) -> list[dict]:
    """Per trace and signal: measured, nominal and corrected features and spectra."""
    out = []
    for row in rows:
        f_drive = row.condition.frequency_hz
        runs: dict[tuple, tuple] = {}  # one run per model, rate and duration: both signals come from it

        def run(sig: Signal, corrected: bool, row=row, runs=runs) -> tuple[dict[str, Signal], Signal]:
            key = (corrected, round(sig.sample_rate_hz, 6), round(float(sig.t[-1] - sig.t[0]), 6))
            if key not in runs:
                runs[key] = _simulated(cfg, row.condition, sig, effects if corrected else [])
            return runs[key]

        for name, sig in measured.get(row.id, {}).items():
            nominal_runs, contact = run(sig, False)
            nominal = nominal_runs[name]
            corrected = run(sig, True)[0][name] if effects else nominal
            spectra = {k: spectrum(s) for k, s in (("measured", sig), ("nominal", nominal), ("corrected", corrected))}
            out.append(
                {
                    "condition": row.id,
                    "signal": name,
                    "trace": str(row.trace),
                    "sample_rate_hz": sig.sample_rate_hz,
                    "measured": features(sig),
                    "nominal": features(nominal),
                    "corrected": features(corrected),
                    "bands": band_shares(spectra["measured"], spectra["nominal"], f_drive),
                    "gait_phase": phase_shares(sig, nominal, contact, f_drive),
                    "spectra": {k: [f.tolist(), p.tolist()] for k, (f, p) in spectra.items()},
                }
            )
    return out


def observables(cfg, rows, effects, num: Numerics) -> list[dict]:
    """Rows with a measured foot amplitude or body-z peak: measured, nominal and corrected."""
    out = []
    for row in rows:
        if row.foot_z_amplitude_um is None and row.body_z_peak_hz is None:
            continue
        entry = {"condition": row.id}
        runs = {"nominal": simulate(cfg, row.condition, num)[0]}
        runs["corrected"] = simulate(cfg, row.condition, num, effects=effects)[0] if effects else runs["nominal"]
        if row.foot_z_amplitude_um is not None:
            entry["foot_z_amplitude_um"] = {"measured": row.foot_z_amplitude_um} | {
                k: float(np.mean(s.foot_z_amplitude_um)) for k, s in runs.items()
            }
        if row.body_z_peak_hz is not None:
            entry["body_z_peak_hz"] = {"measured": row.body_z_peak_hz} | {
                k: float(s.body_z_first_peak_hz) for k, s in runs.items()
            }
        out.append(entry)
    return out
