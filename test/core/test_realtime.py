"""The simulator's pacing (core.realtime.TickClock) without ROS or threads: a simulated wall clock."""

import pytest

from microwalk_ros.core.realtime import TickClock

DT = 20e-6
PERIOD = 1e-3  # a tick: 50 steps


class Run:
    """A simulation stepped by the clock's ticks, on a wall clock the test moves."""

    def __init__(self, rtf: float = 1.0, catch_up: int = 10, max_lag_s: float = 0.25) -> None:
        self.clock = TickClock(catch_up, max_lag_s)
        self.rtf = rtf
        self.now = 100.0
        self.sim_t = 0.0
        self.clock.restart(self.now, self.sim_t)

    def tick(self, compute_s: float = 0.0) -> tuple[int, float]:
        steps = self.clock.steps(self.sim_t, DT, PERIOD, self.rtf)
        self.sim_t += max(steps, 0) * DT
        self.now += compute_s
        sleep = self.clock.ticked(self.now, self.sim_t, PERIOD, self.rtf)
        self.now += sleep
        return steps, sleep


def test_on_time_ticks_advance_one_period_each_and_sleep_to_their_deadline():
    run = Run()
    for k in range(1, 6):
        steps, sleep = run.tick(compute_s=0.2e-3)
        assert steps == 50 and sleep == pytest.approx(0.8e-3)
        assert run.now == pytest.approx(100.0 + k * PERIOD) and run.sim_t == pytest.approx(k * PERIOD)
    assert run.clock.overruns == 0 and run.clock.ticks == 5


def test_a_late_tick_is_an_overrun_and_the_next_ticks_run_back_to_back_until_on_time():
    run = Run()
    run.tick()
    steps, sleep = run.tick(compute_s=3.5e-3)  # a stall of three and a half periods
    assert steps == 50 and sleep == 0.0 and run.clock.overruns == 1 and run.clock.period_overruns == 1
    assert run.clock.worst_lag == pytest.approx(2.5e-3)  # simulated time behind the wall clock
    sleeps = [run.tick()[1] for _ in range(6)]
    assert sleeps[:2] == [0.0, 0.0] and all(s > 0 for s in sleeps[3:])  # back to back, then paced again
    assert run.sim_t == pytest.approx(run.now - 100.0, abs=1e-9)  # on time again, no simulated time skipped
    assert run.clock.dropped == 0


def test_a_tick_advances_at_most_catch_up_ticks_periods_however_far_behind_its_target():
    clock = TickClock(2, 1.0)
    clock.restart(100.0, 0.0)
    assert clock.steps(-0.5, DT, PERIOD, 1.0) == 2 * 50


def test_a_lag_past_the_limit_is_given_up_and_counted_not_chased():
    run = Run(max_lag_s=0.25)
    run.tick()
    run.tick(compute_s=0.4)
    assert run.clock.dropped == 1
    steps, sleep = run.tick()  # deadlines laid out again from the stall's end
    assert steps == 50 and sleep == pytest.approx(PERIOD)
    sim_before = run.sim_t
    run.tick()
    assert run.sim_t - sim_before == pytest.approx(PERIOD)


def test_as_fast_as_possible_advances_a_period_a_tick_and_never_sleeps():
    run = Run(rtf=0.0)
    for _ in range(3):
        steps, sleep = run.tick(compute_s=1e-4)
        assert steps == 50 and sleep == 0.0
    assert run.clock.figures(run.now, run.sim_t, 0.0)["drift_ms"] == 0.0


def test_the_figures_are_the_period_s_and_a_new_period_starts():
    run = Run(rtf=2.0)
    for _ in range(10):
        run.tick(compute_s=0.1e-3)
    fig = run.clock.figures(run.now, run.sim_t, 2.0)
    assert fig["achieved_rtf"] == pytest.approx(2.0, rel=1e-6) and fig["target_rtf"] == 2.0
    assert fig["ticks"] == 10 and fig["tick_rate_hz"] == pytest.approx(2000.0, rel=1e-6)
    assert fig["overruns"] == 0 and fig["worst_lag_ms"] <= 0.0 < fig["worst_lead_ms"]
    again = run.clock.figures(run.now, run.sim_t, 2.0)
    assert again["tick_rate_hz"] == 0.0 and again["ticks"] == 10  # the period's counts restart, the totals stay


def test_paused_figures_say_nothing_achieved_and_nothing_late():
    run = Run()
    run.tick(compute_s=3e-3)
    fig = run.clock.paused_figures(run.sim_t, 1.0)
    assert fig["achieved_rtf"] == 0.0 and fig["overruns_last_period"] == 0 and fig["overruns"] == 1


@pytest.mark.parametrize("catch_up, max_lag", [(0, 0.25), (10, 0.0), (10, float("nan"))])
def test_a_clock_needs_a_positive_catch_up_and_lag(catch_up, max_lag):
    with pytest.raises(ValueError, match="catch_up_ticks"):
        TickClock(catch_up, max_lag)
