"""A stepping simulation of one robot, and the time series a run gives."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import kernel
from .actuation import SquareWave, Waveform, drive_error, highest_frequency_hz, pack
from .robot import Model, RobotParams, RunParams, assemble

EVENT_CAPACITY = 200_000
MEMORY_CHECKED_ABOVE_BYTES = 1 << 26  # recordings larger than this are checked against the free memory
MODELS_KEPT = 8  # time steps whose assembled models a simulation keeps (a live drive's few steps)
# what every command and node says while :meth:`Simulation.compile` runs
COMPILE_NOTICE = "loading the model's compiled kernels (compiling them takes 1-3 min once after an install)"


def available_memory_bytes() -> int | None:
    """The memory free for a new allocation (Linux's MemAvailable), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


@dataclass
class Trajectory:
    """Time series of a run, sampled every ``record_every`` steps.

    ``body_pose`` and ``body_twist`` hold all five body coordinates (forward, vertical,
    pitch, roll, yaw) relative to the standing pose; coordinates outside the DOF set stay
    zero. ``feet`` columns are :data:`kernel.F_Y_REL` ... (relative to the body, and the
    height and velocity relative to ground). ``impulse`` is the normal and tangential
    contact impulse each foot received since the previous sample.
    """

    t: np.ndarray
    body_pose: np.ndarray
    body_twist: np.ndarray
    path: np.ndarray
    feet: np.ndarray
    contact: np.ndarray
    impulse: np.ndarray
    voltage: np.ndarray
    events: np.ndarray  # (n, 5): time, leg, normal velocity before, normal, tangential impulse

    @staticmethod
    def nbytes_for(n_samples: int, n_legs: int) -> int:
        """The memory a recording of ``n_samples`` samples takes (bytes)."""
        floats = 1 + 5 + 5 + 4 + n_legs * (kernel.N_FOOT_REC + 2 + 1)
        return int(n_samples) * (8 * floats + n_legs)

    @classmethod
    def check_fits(cls, n_samples: int, n_legs: int) -> None:
        """ValueError, saying how much, if a recording of ``n_samples`` would not fit in the memory free now."""
        need = cls.nbytes_for(n_samples, n_legs)
        if need <= MEMORY_CHECKED_ABOVE_BYTES:  # a live tick's few samples: no file read per step
            return
        free = available_memory_bytes()
        if free is not None and need > free:
            raise ValueError(
                f"a recording of {n_samples:.4g} samples needs {need / 2**30:.3g} GiB and {free / 2**30:.3g} GiB "
                "of memory is free: shorten the run or lower its sample rate"
            )

    @classmethod
    def empty(cls, n_samples: int, n_legs: int) -> Trajectory:
        cls.check_fits(n_samples, n_legs)
        return cls(
            t=np.zeros(n_samples),
            body_pose=np.zeros((n_samples, 5)),
            body_twist=np.zeros((n_samples, 5)),
            path=np.zeros((n_samples, 4)),
            feet=np.zeros((n_samples, n_legs, kernel.N_FOOT_REC)),
            contact=np.zeros((n_samples, n_legs), dtype=np.int8),
            impulse=np.zeros((n_samples, n_legs, 2)),
            voltage=np.zeros((n_samples, n_legs)),
            events=np.zeros((0, 5)),
        )

    def trimmed(self, n: int, events: np.ndarray) -> Trajectory:
        return Trajectory(
            self.t[:n],
            self.body_pose[:n],
            self.body_twist[:n],
            self.path[:n],
            self.feet[:n],
            self.contact[:n],
            self.impulse[:n],
            self.voltage[:n],
            events,
        )

    def decimated(self, k: int) -> Trajectory:
        """Every k-th sample; impulses are summed over the samples dropped."""
        if k <= 1:
            return self
        n = (len(self.t) // k) * k
        pick = slice(k - 1, n, k)
        imp = self.impulse[:n].reshape(-1, k, *self.impulse.shape[1:]).sum(axis=1)
        return Trajectory(
            self.t[pick],
            self.body_pose[pick],
            self.body_twist[pick],
            self.path[pick],
            self.feet[pick],
            self.contact[pick],
            imp,
            self.voltage[pick],
            self.events,
        )


class Simulation:
    """One robot, its state and its drive; ``step`` advances it in compiled code.

    The robot starts at rest on its feet (or held, with ``dofs='held'``); the first
    drive periods are a transient that summaries discard.
    """

    def __init__(self, robot: RobotParams, run: RunParams, waves: list[Waveform] | None = None) -> None:
        self.model: Model = assemble(robot, run)
        self._models: dict[float, Model] = {run.time_step_s: self.model}  # by time step: see model_at
        n = self.model.n_coordinates
        self.x = np.zeros(n)
        self.v = np.zeros(n)
        self.path = np.zeros(4)
        self.time = np.zeros(1)
        self.contact_state = np.zeros(robot.n_legs, dtype=np.int8)
        self.contact_impulse = np.zeros(2 * robot.n_legs)  # last solve's impulses: warm start
        self._waves = pack([SquareWave(0.0, 1.0)] * robot.n_legs, robot.n_legs)
        self.waveforms: list[Waveform] = []
        self.set_waveforms(waves if waves is not None else [SquareWave(0.0, 1.0)] * robot.n_legs)

    @property
    def t(self) -> float:
        return float(self.time[0])

    @property
    def dt(self) -> float:
        return self.model.run.time_step_s

    def set_waveforms(self, waves: list[Waveform], time_step_s: float | None = None) -> None:
        """Replace the drive, and with ``time_step_s`` the step it runs at (the state goes on).

        Raises ``ValueError``, changing nothing, if the step cannot resolve the drive.
        """
        dt = self.dt if time_step_s is None else time_step_s
        problem = drive_error(waves, dt)
        if problem:
            raise ValueError(problem)
        if dt != self.dt:
            self.model = self.model_at(dt)
        self._waves = pack(list(waves), self.model.n_legs)
        self.waveforms = list(waves)
        self.wave_state = np.full((self.model.n_legs, 3), -np.inf)

    def model_at(self, time_step_s: float) -> Model:
        """This robot's model at another time step (assembled once per step, then kept).

        Only the matrices over a step depend on it (the modes' propagators, the body's
        implicit matrix): the coordinates, and so the state, are the same, which is why
        :meth:`set_waveforms` can change the step mid-run. Assembling takes
        10-40 ms; callers with a real-time thread call this first, outside their lock.
        """
        model = self._models.get(time_step_s)
        if model is None:  # (RunParams checks the step)
            model = assemble(self.model.robot, replace(self.model.run, time_step_s=time_step_s))
            if len(self._models) >= MODELS_KEPT:  # the oldest but the one built first (the reference step)
                self._models.pop(list(self._models)[1])
            self._models[time_step_s] = model
        return model

    def reset(self) -> None:
        """Back to rest at the origin, time zero; the drive is kept."""
        self.x[:] = 0.0
        self.v[:] = 0.0
        self.path[:] = 0.0
        self.time[0] = 0.0
        self.contact_state[:] = 0
        self.contact_impulse[:] = 0.0
        self.wave_state[:, 1] = -np.inf

    def compile(self) -> float:
        """Compile (or load from numba's cache) the stepping kernel; returns the seconds it took.

        Takes minutes the first time after an install or with an empty ``NUMBA_CACHE_DIR``,
        a fraction of a second after; advances nothing. Real-time users call it before
        starting their clock.
        """
        import time

        t0 = time.perf_counter()
        self.step(0, 1)
        return time.perf_counter() - t0

    def energy_j(self) -> float:
        return self.model.energy_j(self.x, self.v)

    def step(self, n_steps: int, record_every: int = 0) -> Trajectory:
        """Advance ``n_steps`` time steps, recording every ``record_every`` (0: none)."""
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        m, w = self.model, self._waves
        n_samples = n_steps // record_every if record_every > 0 else 0
        rec = Trajectory.empty(n_samples, m.n_legs)
        capacity = min(EVENT_CAPACITY, m.n_legs * (n_steps + 1)) if record_every > 0 else 1
        events = np.zeros((capacity, 5))
        event_count = np.zeros(1, dtype=np.int64)
        data = kernel.StepData(
            self.time, self.x, self.v, self.path, self.wave_state, self.contact_state, self.contact_impulse
        )
        recording = kernel.Recording(
            rec.t,
            rec.body_pose,
            rec.body_twist,
            rec.path,
            rec.feet,
            rec.contact,
            rec.impulse,
            rec.voltage,
            events,
            event_count,
        )
        n = kernel.advance(n_steps, record_every, m.step_model, w, data, recording)
        return rec.trimmed(n, events[: event_count[0]].copy())

    def run(self, duration_s: float, sample_rate_hz: float | None = None) -> Trajectory:
        """Advance ``duration_s`` seconds and return the samples (default: 20 per drive period)."""
        if not duration_s > 0:
            raise ValueError(f"duration must be > 0 s, got {duration_s}")
        if sample_rate_hz is None:
            f = highest_frequency_hz(self.waveforms)
            sample_rate_hz = max(1000.0, 20.0 * f)
        record_every = max(1, int(round(1.0 / (sample_rate_hz * self.dt))))
        return self.step(int(round(duration_s / self.dt)), record_every)
