"""Pacing to absolute deadlines, with a fake clock: no drift, overruns counted, catch-up, resync, jitter."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from runtime import pacing
from runtime.errors import UserError

PACERS = pytest.mark.parametrize("module", [pacing], ids=["shared"])


class FakeClock:
    """A monotonic clock that moves only when told; sleep() advances it."""

    def __init__(self, start: float = 100.0) -> None:
        self.now = start
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> bool:
        self.sleeps.append(seconds)
        self.now += seconds
        return True

    def work(self, seconds: float) -> None:
        self.now += seconds


def run_cycles(module, works: list[float], period: float = 0.05, **kwargs):
    """Run one cycle per work duration; the start time of each and the pacer."""
    clock = FakeClock()
    pacer = module.Pacer(period, clock=clock, **kwargs)
    pacer.start()
    starts = []
    for work in works:
        assert pacer.wait(clock.sleep)
        starts.append(clock.now)
        clock.work(work)
        pacer.done()
    return np.asarray(starts) - 100.0, pacer


@PACERS
@settings(max_examples=50, deadline=None)
@given(works=st.lists(st.floats(0.0, 0.049), min_size=1, max_size=200))
def test_cycles_start_on_absolute_deadlines_whatever_the_work_takes(module, works: list[float]) -> None:
    starts, pacer = run_cycles(module, works)
    assert_allclose(starts, 0.05 * np.arange(len(works)), atol=1e-9)
    assert pacer.overruns == 0


@PACERS
def test_a_late_cycle_counts_one_overrun_and_the_schedule_catches_up(module) -> None:
    starts, pacer = run_cycles(module, [0.01, 0.12, 0.01, 0.01, 0.01])
    # Cycle 1 ends at 0.17, after the deadlines 0.10 and 0.15: cycles 2 and 3 start at once.
    assert_allclose(starts, [0.0, 0.05, 0.17, 0.18, 0.20], atol=1e-9)
    assert pacer.overruns == 2
    assert pacer.resyncs == 0


@PACERS
def test_a_stall_longer_than_the_lag_limit_re_anchors_instead_of_racing(module) -> None:
    starts, pacer = run_cycles(module, [0.01, 2.0, 0.01, 0.01], max_lag_s=0.5)
    assert_allclose(starts, [0.0, 0.05, 2.05, 2.10], atol=1e-9)
    assert pacer.resyncs == 1


@PACERS
def test_jitter_statistics_are_the_lateness_of_cycle_starts(module) -> None:
    clock = FakeClock()
    pacer = module.Pacer(0.01, clock=clock, window=100)
    pacer.start()
    lateness = [0.0, 0.001, 0.002, 0.003, 0.004]
    for late in lateness:
        due = pacer.deadline

        def oversleep(seconds: float, late: float = late) -> bool:
            clock.now += seconds + late  # the OS wakes us late
            return True

        pacer.wait(oversleep)
        assert_allclose(clock.now - due, late, atol=1e-12)
        pacer.done()
    p50, p99, peak = pacer.jitter.stats()
    assert_allclose((p50, peak), (0.002, 0.004), atol=1e-12)
    assert_allclose(p99, np.percentile(lateness, 99), atol=1e-12)


@PACERS
def test_the_jitter_window_keeps_only_the_newest_samples(module) -> None:
    window = module.JitterWindow(3)
    for late in (9.0, 1.0, 2.0, 3.0):
        window.add(late)
    assert window.stats()[2] == 3.0
    assert window.count == 4


@PACERS
def test_a_stop_during_the_sleep_ends_the_loop(module) -> None:
    clock = FakeClock()
    pacer = module.Pacer(0.05, clock=clock)
    pacer.start()
    assert pacer.wait(clock.sleep)
    pacer.done()
    assert not pacer.wait(lambda seconds: False)


@PACERS
def test_a_loop_that_is_always_late_still_sees_a_stop(module) -> None:
    clock = FakeClock()
    pacer = module.Pacer(0.01, clock=clock, max_lag_s=1e9)
    pacer.start()
    for _ in range(5):
        assert pacer.wait(lambda seconds: True)
        clock.work(0.05)  # every cycle takes five periods: never a positive sleep again
        pacer.done()
    assert not pacer.wait(lambda seconds: False)
    assert pacer.overruns == 5


class TickingClock(FakeClock):
    """A fake clock that also moves by ``tick`` at every read, as a real one does while a loop spins on it."""

    def __init__(self, tick: float) -> None:
        super().__init__()
        self.tick = tick
        self.reads = 0

    def __call__(self) -> float:
        self.reads += 1
        self.now += self.tick
        return self.now


@PACERS
def test_a_spinning_pacer_sleeps_short_of_the_deadline_and_starts_on_it(module) -> None:
    clock = TickingClock(tick=1e-6)
    pacer = module.Pacer(0.01, clock=clock, spin_s=0.0003)
    pacer.start()
    for k in range(1, 6):
        assert pacer.wait(clock.sleep)
        due = pacer.deadline
        assert 0.0 <= clock.now - due <= 2e-6  # started within a tick or two of the deadline
        assert pacer.last_lateness_s <= 2e-6
        clock.work(0.002)
        pacer.done()
    # Each sleep ends 0.3 ms short of the deadline: the rest is spent reading the clock.
    assert_allclose(clock.sleeps[1:], [0.01 - 0.002 - 0.0003] * 4, atol=1e-5)
    assert clock.reads > 4 * 250
    assert pacer.overruns == 0


@PACERS
def test_a_pacer_without_spin_sleeps_all_the_way_to_the_deadline(module) -> None:
    clock = TickingClock(tick=1e-6)
    pacer = module.Pacer(0.01, clock=clock)
    pacer.start()
    for _ in range(3):
        assert pacer.wait(clock.sleep)
        clock.work(0.002)
        pacer.done()
    assert_allclose(clock.sleeps[1:], [0.01 - 0.002] * 2, atol=1e-5)
    assert clock.reads < 20


@PACERS
@pytest.mark.parametrize("spin_s", [-0.001, 0.01, 0.02])
def test_a_spin_must_be_shorter_than_the_period_and_not_negative(module, spin_s: float) -> None:
    with pytest.raises(ValueError, match="spin before a deadline"):
        module.Pacer(0.01, spin_s=spin_s)


@PACERS
def test_a_period_must_be_positive(module) -> None:
    with pytest.raises(ValueError, match="positive"):
        module.Pacer(0.0)


def test_settling_the_collector_freezes_what_lives_so_later_collections_skip_it() -> None:
    import gc

    from runtime.pacing import settle_garbage_collector

    survivor = [[] for _ in range(1000)]  # lists: tracked by the collector
    try:
        frozen = settle_garbage_collector()
        assert frozen == gc.get_freeze_count() and frozen >= len(survivor)
        old = {id(x) for x in gc.get_objects(generation=2)}
        assert not any(id(x) in old for x in survivor)  # frozen: no generation walks them any more
        garbage = [[] for _ in range(10)]
        for item in garbage:
            item.append(item)  # cycles made after the freeze are still collected
        del garbage, item
        assert gc.collect() >= 10
    finally:
        gc.unfreeze()


def _alone(script: str) -> str:
    """What ``script`` prints, run in a process of its own: the test runner's scheduling stays as it is."""
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=30, check=True).stdout


def test_entering_real_time_sets_sched_fifo_or_says_what_it_needs() -> None:
    script = (
        "import os\n"
        "from protocol.errors import ProtocolError\n"
        "from runtime.pacing import enter_real_time\n"
        "try:\n"
        "    enter_real_time(10)\n"
        "except ProtocolError as error:\n"
        "    print('refused', error)\n"
        "else:\n"
        "    print('policy', os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority)\n"
    )
    out = _alone(script)
    if os.geteuid() == 0:
        assert out.split() == ["policy", "True", "10"]
    else:
        assert out.startswith("refused") and "CAP_SYS_NICE" in out


def test_entering_real_time_tells_the_role_s_log_the_priority_and_the_memory_lock() -> None:
    script = (
        "import logging, sys\n"
        "from protocol.errors import ProtocolError\n"
        "from runtime.pacing import enter_real_time\n"
        "logging.basicConfig(level=logging.INFO, format='%(name)s %(message)s', stream=sys.stdout)\n"
        "try:\n"
        "    locked = enter_real_time(10, logging.getLogger('role'))\n"
        "except ProtocolError:\n"
        "    print('refused')\n"
        "else:\n"
        "    print('locked', locked)\n"
    )
    out = _alone(script)
    if os.geteuid() == 0:
        locked = out.splitlines()[-1] == "locked True"
        assert out.splitlines()[0] == f"role real time: SCHED_FIFO priority 10, memory {'locked' if locked else 'not locked'}"
    else:
        assert out.strip() == "refused"  # nothing said of a policy not taken


@pytest.mark.parametrize("priority", [0, 100, -5])
def test_a_real_time_priority_outside_1_to_99_is_refused(priority: int) -> None:
    from protocol.errors import ProtocolError
    from runtime.pacing import enter_real_time

    with pytest.raises(ProtocolError, match="1 to 99"):
        enter_real_time(priority)


def test_overrun_lines_come_at_most_once_an_interval_and_count_the_ones_held_back() -> None:
    log = pacing.OverrunLog(interval_s=1.0)
    assert log.note(10.0, "a") == "a"
    assert log.note(10.2, "b") is None
    assert log.note(10.9, "c") is None
    assert log.note(11.1, "d") == "d (and 2 more since the last line)"
    assert log.note(13.0, "e") == "e"


def test_the_pacer_keeps_the_last_cycle_starts_lateness() -> None:
    clock = FakeClock()
    pacer = pacing.Pacer(0.01, clock=clock)
    pacer.start()
    assert pacer.wait(lambda s: True)  # due now, on time
    clock.now += 0.004
    pacer.done()
    clock.now += 0.009  # 3 ms past the next deadline
    assert pacer.wait(lambda s: True)
    assert pacer.last_lateness_s == pytest.approx(0.003)


def test_the_collector_clock_sums_the_collections_it_sees_and_unhooks_itself() -> None:
    import gc

    ticks = iter(range(0, 1000, 1))
    gc.disable()  # only the two collections asked for below
    try:
        with pacing.CollectorClock(clock=lambda: float(next(ticks))) as watch:
            assert watch in gc.callbacks
            gc.collect()
            gc.collect()
    finally:
        gc.enable()
    assert watch not in gc.callbacks
    assert watch.spent_s == 2.0 and watch.longest_s == 1.0  # each collection: start at t, stop at t + 1


@pytest.mark.parametrize("spin_ms", [-0.1, 5.0, 7.0])
def test_a_spin_of_half_the_wall_period_or_more_is_a_user_error_naming_both(spin_ms: float) -> None:
    with pytest.raises(UserError, match=rf"spin of {spin_ms:.4g} ms .* this one is 10 ms"):
        pacing.check_spin(spin_ms * 1e-3, 0.010)


def test_a_spin_under_half_the_wall_period_is_taken() -> None:
    pacing.check_spin(0.0, 0.010)
    pacing.check_spin(0.0049, 0.010)


def test_sleep_unless_sleeps_while_its_event_is_clear_and_says_stop_once_it_is_set() -> None:
    stop = threading.Event()
    sleep = pacing.sleep_unless(stop)
    assert sleep(0.0) is True
    stop.set()
    assert sleep(60.0) is False  # at once: the event is set
