"""Pacing a simulation to the wall clock: tick deadlines, catch-up, and the lag figures.

A plain class, no ROS and no threads of its own: the simulator node's tick thread asks it
how many steps the next tick advances, tells it when the tick ended, sleeps for as long as
it says, and publishes its figures. Deadlines are absolute (the ``n``-th tick is due at
``wall0 + n period / rtf``), so a late tick is followed by back-to-back ones until the
simulation is on time again, at most ``catch_up_ticks`` periods per tick; behind by more
than ``max_lag_s``, the lag is given up (counted as a dropped run) rather than chased.
"""

from __future__ import annotations


class TickClock:
    """Deadlines and lag of a simulation advanced in ticks of ``period`` simulated seconds."""

    def __init__(self, catch_up_ticks: int, max_lag_s: float) -> None:
        if catch_up_ticks < 1 or not max_lag_s > 0:
            raise ValueError(f"need catch_up_ticks >= 1 and max_lag_s > 0, got {catch_up_ticks} and {max_lag_s}")
        self.catch_up_ticks = catch_up_ticks
        self.max_lag_s = max_lag_s
        self.ticks = 0  # since the start
        self.overruns = 0  # ticks that ended a whole period or more after their deadline
        self.dropped = 0  # lags given up
        self.restart(0.0, 0.0)

    def restart(self, now: float, sim_t: float) -> None:
        """New deadlines from ``now`` (after a pause, a rebuild, a new rate); simulated time goes on."""
        self.wall0, self.sim0, self.tick = now, sim_t, 0
        self._new_period(now, sim_t)

    def _new_period(self, now: float, sim_t: float) -> None:
        self.period_wall0, self.period_sim0 = now, sim_t
        self.period_ticks = self.period_overruns = 0
        self.worst_lag = self.worst_lead = 0.0  # simulated time behind / ahead of the wall clock at a tick's end

    def steps(self, sim_t: float, time_step_s: float, period: float, rtf: float) -> int:
        """Steps the next tick advances: to its simulated target (``rtf`` 0: one period, as fast as possible)."""
        self.tick += 1
        per_tick = max(1, int(round(period / time_step_s)))
        if rtf > 0:
            target = self.sim0 + self.tick * period
            return min(int(round((target - sim_t) / time_step_s)), self.catch_up_ticks * per_tick)
        return per_tick

    def ticked(self, now: float, sim_t: float, period: float, rtf: float) -> float:
        """Account for a tick that ended at ``now``; returns the seconds to sleep until the next deadline."""
        self.ticks += 1
        self.period_ticks += 1
        if not rtf > 0:
            return 0.0
        deadline = self.wall0 + self.tick * period / rtf
        lead = rtf * (deadline - now)  # simulated minus wall-clock time now
        self.worst_lag = max(self.worst_lag, -lead)
        self.worst_lead = max(self.worst_lead, lead)
        if now > deadline + period / rtf:  # a whole tick late: an overrun
            self.overruns += 1
            self.period_overruns += 1
            if now - deadline > self.max_lag_s:  # too far behind to catch up: give the lag up
                self.wall0, self.sim0, self.tick = now, sim_t, 0
                self.dropped += 1
            return 0.0  # otherwise the next tick runs at once and catches up
        return max(deadline - now, 0.0)

    def figures(self, now: float, sim_t: float, rtf: float) -> dict:
        """The figures of the period since the last call (which starts a new one)."""
        wall = now - self.period_wall0
        drift = (sim_t - self.sim0) - rtf * (now - self.wall0) if rtf > 0 else 0.0
        out = self._figures(
            (sim_t - self.period_sim0) / wall if wall > 0 else 0.0,
            rtf,
            self.period_ticks / wall if wall > 0 else 0.0,
            self.period_overruns,
            sim_t,
            drift,
            self.worst_lag,
            self.worst_lead,
        )
        self._new_period(now, sim_t)
        return out

    def paused_figures(self, sim_t: float, rtf: float) -> dict:
        """The figures while paused: nothing achieved, nothing late."""
        return self._figures(0.0, rtf, 0.0, 0, sim_t, 0.0, 0.0, 0.0)

    def _figures(self, achieved, target, tick_rate, period_overruns, sim_t, drift, worst_lag, worst_lead) -> dict:
        return {
            "achieved_rtf": achieved,
            "target_rtf": target,
            "tick_rate_hz": tick_rate,
            "ticks": self.ticks,
            "overruns": self.overruns,
            "dropped_tick_runs": self.dropped,
            "overruns_last_period": period_overruns,
            "sim_time_s": sim_t,
            "drift_ms": 1e3 * drift,
            "worst_lag_ms": 1e3 * worst_lag,
            "worst_lead_ms": 1e3 * worst_lead,
        }
