"""The runner's deadline accounting, exactly, on a clock that moves only when told to.

At 100 Hz a tick starting more than 20 % of its period (2 ms) late is an overrun; ticks whose
whole period passed during a stall are missed (skipped, never run back to back); ticks a
controller sleeps through with ``wake_at`` are slept, neither run nor missed.
"""

import pytest

from stewart_cli.control.runner import ESTOP_POLL_S, OVERRUN_FRACTION, Command, _Loop, run
from stewart_cli.errors import EStopError

from runner_fakes import FakeClock, FakePlatform, Script

PERIOD = 0.01


@pytest.fixture
def platform(config):
    return FakePlatform(config)


def test_ticks_land_on_the_grid_with_one_read_of_each_kind_per_tick(platform):
    script = Script(10)
    outcome = run(platform, script)
    assert [t.t for t in script.seen] == [pytest.approx(i * PERIOD, abs=1e-12) for i in range(10)]
    assert [t.index for t in script.seen] == list(range(10))
    loop = outcome.loop
    assert (loop.ticks, loop.overruns, loop.missed, loop.slept) == (10, 0, 0, 0)
    assert platform.reads == 10 and platform.observes == 10
    assert outcome.stopped_by == "done"


@pytest.mark.parametrize(("late_fraction", "overruns"), [(0.1, 0), (0.3, 1), (0.5, 1)])
def test_a_tick_late_by_more_than_the_fraction_is_an_overrun(platform, late_fraction, overruns):
    """Step 2 takes one period plus a fraction: tick 3 starts that fraction late."""
    assert OVERRUN_FRACTION == 0.2
    stall = {2: lambda tick: platform.clock.stall(PERIOD * (1 + late_fraction))}
    outcome = run(platform, Script(6, stall))
    assert (outcome.loop.ticks, outcome.loop.overruns, outcome.loop.missed) == (6, overruns, 0)
    assert outcome.loop.worst_lateness_s == pytest.approx(late_fraction * PERIOD)


def test_ticks_whose_period_passed_in_a_stall_are_missed_not_run_back_to_back(platform):
    """Step 2 (at 20 ms) stalls 35 ms: ticks 3 and 4 (30, 40 ms) are gone; tick 5 (50 ms) runs
    at 55 ms, half a period late: one overrun."""
    script = Script(8, {2: lambda tick: platform.clock.stall(0.035)})
    outcome = run(platform, script)
    assert [t.index for t in script.seen] == [0, 1, 2, 5, 6, 7, 8, 9]
    assert script.seen[3].t == pytest.approx(0.05)
    loop = outcome.loop
    assert (loop.ticks, loop.overruns, loop.missed, loop.slept) == (8, 1, 2, 0)
    assert loop.worst_lateness_s == pytest.approx(0.025)  # tick 3 was due at 30 ms


def test_wake_at_sleeps_to_the_first_tick_at_or_after_it_in_one_call(platform):
    def hold(tick):
        return Command(wake_at=tick.t + 3.0049)  # a 3 s hold, off the grid

    script = Script(3, {1: hold})
    outcome = run(platform, script)
    assert [t.index for t in script.seen] == [0, 1, 302]  # 3.02 s: first deadline >= 3.0149 s
    assert script.seen[2].t == pytest.approx(3.02)
    loop = outcome.loop
    assert (loop.ticks, loop.overruns, loop.missed, loop.slept) == (3, 0, 0, 300)
    assert len(platform.clock.sleeps) == 3  # one sleep per tick run, the hold included
    assert platform.reads == 3


def test_a_wake_time_already_due_changes_nothing(platform):
    script = Script(4, {1: lambda tick: Command(wake_at=tick.t)})
    outcome = run(platform, script)
    assert [t.index for t in script.seen] == [0, 1, 2, 3] and outcome.loop.slept == 0


def test_the_rate_sets_the_period(platform):
    script = Script(3)
    run(platform, script, rate_hz=50.0)
    assert [t.t for t in script.seen] == [pytest.approx(i * 0.02) for i in range(3)]


class LatchedBy(FakeClock):
    """A clock that takes wall time to sleep, and another process's e-stop latched at ``at``."""

    realtime = True

    def __init__(self, latch, at: float):
        super().__init__()
        self.latch, self.at = latch, at

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        if self.t >= self.at:
            self.latch.set("operator e-stop")


def test_a_long_hold_in_wall_time_ends_within_a_slice_of_an_estop(platform):
    """A 600 s hold (scan --hold 600) on hardware or a realtime twin, e-stopped from another
    terminal 1 s into it: the run ends then, not when the hold was to end (it did, 599 s later)."""
    platform.clock = LatchedBy(platform.latch, at=1.0)
    script = Script(3, {1: lambda tick: Command(wake_at=tick.t + 600.0)})
    with pytest.raises(EStopError):
        run(platform, script)
    assert 1.0 <= platform.clock.t <= 1.0 + ESTOP_POLL_S + 1e-9
    assert len(script.seen) == 2  # the controller was not woken for the end of the hold


def test_a_hold_cut_short_counts_the_ticks_it_slept_not_those_it_planned(platform):
    """An e-stop 1 s into a 600 s hold: the loop's statistics said 60000 ticks slept (the
    whole hold, counted when it was planned), about 100 having passed."""
    platform.clock = LatchedBy(platform.latch, at=1.0)
    loop = _Loop(platform, Script(3, {1: lambda tick: Command(wake_at=tick.t + 600.0)}),
                 100.0, None, OVERRUN_FRACTION)
    with pytest.raises(EStopError):
        loop.run()
    assert 98 <= loop.stats.slept <= 100 + ESTOP_POLL_S * 100
